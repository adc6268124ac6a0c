"""Deep ensembles of interpreter modules: several independently trained members, one prediction.

A few hundred crowd-sourced sentences leave a single text encoder's reading of an unseen sentence partly
to chance (its initialisation and batch order). Averaging members trained from different seeds on the same
texts reduces that variance. On held-out *train* sentences a 3-member budgetary ensemble had a lower
threshold MSE than its members (docs/INTERPRETER.md, "Ensembles").

The ensembles keep their members' interface, so a :class:`~sb3_polco.interpreter.model.ConstraintInterpreter`
with ``InterpreterConfig.members > 1`` is used, saved and loaded like any other: the text vector is the
concatenation of the members' vectors, M̂_C the mean of their probabilities and ĥ_C the mean of their
budgets. Sequential interpreters (with a memory state per member) cannot be ensembled yet.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sb3_polco.interpreter.mask_module import MaskModule
from sb3_polco.interpreter.threshold_module import ThresholdModule


class MaskEnsemble(nn.Module):
    """Mask modules whose M̂_C probabilities are averaged.

    :param members: the members (same kind and sizes)
    """

    def __init__(self, members: list[MaskModule]) -> None:
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"MaskEnsemble: got {len(members)} member(s); an ensemble needs at least 2")
        self.members = nn.ModuleList(members)
        self._sizes = [member.text_size for member in members]

    @property
    def text_size(self) -> int:
        return sum(self._sizes)

    def encode_text(self, ids: torch.Tensor) -> torch.Tensor:
        """(B, sum of the members' text sizes): the members' text vectors side by side."""
        return torch.cat([member.encode_text(ids) for member in self.members], dim=-1)

    def member_logits(self, types: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """(K, N, 7, 7) logits of each member (each trained on its own loss)."""
        parts = text.split(self._sizes, dim=-1)
        return torch.stack([member(types, part) for member, part in zip(self.members, parts)])

    def forward(self, types: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """(N, 7, 7) logits of the mean probability, log(mean σ(l)) - log(mean σ(-l)), computed in log space."""
        logits = self.member_logits(types, text)
        return torch.logsumexp(F.logsigmoid(logits), dim=0) - torch.logsumexp(F.logsigmoid(-logits), dim=0)


class ThresholdEnsemble(nn.Module):
    """Threshold modules whose ĥ_C are averaged.

    :param members: the members
    """

    def __init__(self, members: list[ThresholdModule]) -> None:
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"ThresholdEnsemble: got {len(members)} member(s); an ensemble needs at least 2")
        self.members = nn.ModuleList(members)

    def member_thresholds(self, ids: torch.Tensor) -> torch.Tensor:
        """(K, B) ĥ_C of each member."""
        return torch.stack([member(ids) for member in self.members])

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        return self.member_thresholds(ids).mean(dim=0)
