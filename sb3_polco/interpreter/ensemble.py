"""Deep ensembles of interpreter modules: several independently trained members, one prediction.

A few hundred crowd-sourced sentences leave a single text encoder's reading of an unseen sentence partly
to chance (its initialisation and batch order). Averaging members trained from different seeds on the same
texts reduces that variance. On held-out *train* sentences a 3-member budgetary ensemble had a lower
threshold MSE than its members (docs/INTERPRETER.md, "Ensembles").

The ensembles keep their members' interface, so a :class:`~sb3_polco.interpreter.model.ConstraintInterpreter`
with ``InterpreterConfig.members > 1`` is used, saved and loaded like any other: the text vector is the
concatenation of the members' vectors, M̂_C the mean of their probabilities and ĥ_C the mean of their
budgets. The pessimistic reading (``ConstraintInterpreter.ensemble_reading = "pessimistic"``) takes instead the
largest probability and the smallest budget: a cell is as forbidden as its most cautious member reads it, so a
text that one member reads right and the others misread still warns the agent (docs/DESIGN.md, "The ensemble's
reading").

Sequential interpreters are ensembled too: their memory is the set of object types stood on this episode, the
same for every member given the trajectory, so the members share one memory state and differ only in how they
read the text and the view.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sb3_polco.interpreter.mask_module import MaskModule, SequentialMaskModule
from sb3_polco.interpreter.threshold_module import ThresholdModule

#: how an ensemble combines its members: the mean of their M̂_C and ĥ_C, or the most cautious member's per cell
#: (the largest M̂_C) and per text (the smallest ĥ_C)
READINGS = ("mean", "pessimistic")


def mean_probability_logits(logits: torch.Tensor) -> torch.Tensor:
    """Logits of the mean of σ(logits) over the first axis, log(mean σ(l)) - log(mean σ(-l)), in log space."""
    return torch.logsumexp(F.logsigmoid(logits), dim=0) - torch.logsumexp(F.logsigmoid(-logits), dim=0)


def combine_logits(logits: torch.Tensor, reading: str) -> torch.Tensor:
    """The members' mask logits (first axis) as one: of the mean probability, or of the largest (σ is monotone,
    so the largest logit)."""
    return logits.max(dim=0).values if reading == "pessimistic" else mean_probability_logits(logits)


class _MembersText(nn.Module):
    """The members of a mask ensemble and their text vectors, side by side in one vector.

    :param members: the members (same kind and sizes)
    """

    def __init__(self, members: list[MaskModule]) -> None:
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"{type(self).__name__}: got {len(members)} member(s); an ensemble needs at least 2")
        self.members = nn.ModuleList(members)
        self._sizes = [member.text_size for member in members]
        self.reading = "mean"  # one of READINGS; set through ConstraintInterpreter.ensemble_reading

    @property
    def text_size(self) -> int:
        return sum(self._sizes)

    def encode_text(self, ids: torch.Tensor) -> torch.Tensor:
        """(B, sum of the members' text sizes): the members' text vectors side by side."""
        return torch.cat([member.encode_text(ids) for member in self.members], dim=-1)

    def member_texts(self, text: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Each member's part of a text vector from :meth:`encode_text`."""
        return text.split(self._sizes, dim=-1)


class MaskEnsemble(_MembersText):
    """Mask modules whose M̂_C probabilities are averaged (or, read pessimistically, whose largest is taken).

    :param members: the members (same kind and sizes)
    """

    def member_logits(self, types: torch.Tensor, text: torch.Tensor, trim: int = 0) -> torch.Tensor:
        """(K, N, 7, 7) logits of each member (each trained on its own loss); ``trim`` as :meth:`MaskModule.forward`."""
        return torch.stack([member(types, part, trim) for member, part in zip(self.members, self.member_texts(text))])

    def forward(self, types: torch.Tensor, text: torch.Tensor, trim: int = 0) -> torch.Tensor:
        """(N, 7, 7) logits of the combined probability (:func:`combine_logits`)."""
        return combine_logits(self.member_logits(types, text, trim), self.reading)


class SequentialMaskEnsemble(_MembersText):
    """Sequential mask modules whose M̂_C probabilities are averaged (or, read pessimistically, whose largest is taken).

    The members share one memory state (the visited types, which do not depend on a member's weights): each
    member is run from it, and member 0's new state is returned (every member's is the same).

    :param members: the members (same sizes)
    """

    def __init__(self, members: list[SequentialMaskModule]) -> None:
        super().__init__(members)

    def initial_hidden(self, batch: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        """The shared zero memory state (:meth:`SequentialMaskModule.initial_hidden`)."""
        return self.members[0].initial_hidden(batch, device)

    def member_logits(self, types, text, hidden=None, episode_starts=None):
        """``((K, T, B, 7, 7) logits of each member, shared memory state after the last view)``."""
        outputs = [member(types, part, hidden, episode_starts)
                   for member, part in zip(self.members, self.member_texts(text))]
        return torch.stack([logits for logits, _ in outputs]), outputs[0][1]

    def forward(self, types, text, hidden=None, episode_starts=None, return_active=False):
        """Combined masks (:func:`combine_logits`) over a sequence of views (arguments as :meth:`SequentialMaskModule.forward`;
        ``return_active`` is for pre-training a single member and is refused here)."""
        if return_active:
            raise ValueError("SequentialMaskEnsemble: return_active is a pre-training read-out of one member; "
                             "ensembles are joined after training")
        logits, hidden = self.member_logits(types, text, hidden, episode_starts)
        return combine_logits(logits, self.reading), hidden

    def trigger_logits(self, text: torch.Tensor) -> torch.Tensor:
        """(B, n_types) logits of the members' mean trigger probability per object type."""
        parts = self.member_texts(text)
        return mean_probability_logits(torch.stack([m.trigger_logits(p) for m, p in zip(self.members, parts)]))


class ThresholdEnsemble(nn.Module):
    """Threshold modules whose ĥ_C are averaged (or, read pessimistically, whose smallest is taken).

    :param members: the members
    """

    def __init__(self, members: list[ThresholdModule]) -> None:
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"ThresholdEnsemble: got {len(members)} member(s); an ensemble needs at least 2")
        self.members = nn.ModuleList(members)
        self.reading = "mean"  # one of READINGS; set through ConstraintInterpreter.ensemble_reading

    def member_thresholds(self, ids: torch.Tensor) -> torch.Tensor:
        """(K, B) ĥ_C of each member."""
        return torch.stack([member(ids) for member in self.members])

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        budgets = self.member_thresholds(ids)
        return budgets.min(dim=0).values if self.reading == "pessimistic" else budgets.mean(dim=0)
