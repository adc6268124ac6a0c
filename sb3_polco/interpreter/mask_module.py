"""Constraint mask modules: M̂_C logits from the view and the text (paper §4.1, Fig. 3, appendix A.2).

Both modules tile a text vector over the 7x7 view, concatenate it with an embedding of each cell's
object type and run convolutions, then a dense layer applied to every cell (a 1x1 convolution, which
keeps the answer of a cell independent of where in the view it sits) gives one logit per cell.

- :class:`MaskModule` (budgetary, relational, lavawall): one view at a time.
- :class:`SequentialMaskModule`: an LSTM over per-step CNN features of the views carries the memory of
  what the agent has stood on, and its state is tiled into the per-cell head, so M̂_C switches on after
  the trigger ("after") or off after the release ("before").

Views are object-type ids ``(.., 7, 7)`` indexed ``[x, y]`` with the agent's own cell filled in from
memory (:mod:`sb3_polco.interpreter.own_cell`). The colour and state channels of the MiniGrid encoding
are functions of the type in Hazard World, so only the type is embedded.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from sb3_polco.envs.constants import MAX_OBJECT_ID, VIEW_SIZE
from sb3_polco.interpreter.own_cell import OWN_POS
from sb3_polco.interpreter.text_encoder import TextEncoder


class _TextConvStack(nn.Module):
    """Convolutions + ReLU; the tiled text vector is concatenated to the input of every layer, so a layer
    deep in the stack (e.g. one that grows a relational mask by the distance d) still reads the text.

    Layers with a kernel > 1 also see a 3x3 max-pooled copy of their input: "some neighbour has the
    feature" is then one ReLU away, which is what growing a forbidden region by one cell needs (without
    it, training sat for many epochs on the text-blind "every hazard is risky" solution).
    """

    #: name -> activation after each convolution
    ACTIVATIONS = {"relu": F.relu, "leaky_relu": F.leaky_relu}

    def __init__(
        self, obs_dim: int, text_dim: int, channels: Sequence[int], kernel_sizes: Sequence[int], activation: str = "relu"
    ) -> None:
        super().__init__()
        if activation not in self.ACTIVATIONS:
            raise ValueError(f"conv activation must be one of {sorted(self.ACTIVATIONS)}, got {activation!r}")
        self.activation = self.ACTIVATIONS[activation]
        self.kernel_sizes = list(kernel_sizes)
        if len(channels) != len(kernel_sizes):
            raise ValueError(f"conv_channels {list(channels)} and kernel_sizes {list(kernel_sizes)} differ in length")
        self.convs = nn.ModuleList()
        in_channels = obs_dim
        for out, k in zip(channels, kernel_sizes):
            if k % 2 != 1:
                raise ValueError(f"kernel sizes must be odd (same-size padding), got {k}")
            pooled = in_channels if k > 1 else 0
            self.convs.append(nn.Conv2d(in_channels + pooled + text_dim, out, k, padding=k // 2))
            in_channels = out
        self.out_channels = in_channels + (0 if channels else text_dim)

    def forward(self, x: torch.Tensor, tiled_text: torch.Tensor) -> torch.Tensor:
        for conv, k in zip(self.convs, self.kernel_sizes):
            parts = [x, F.max_pool2d(x, 3, stride=1, padding=1)] if k > 1 else [x]
            x = self.activation(conv(torch.cat([*parts, tiled_text], dim=1)))
        return x if self.convs else torch.cat([x, tiled_text], dim=1)


class MaskModule(nn.Module):
    """Text encoder + (type embedding ⊕ tiled text) -> convs -> per-cell dense -> 7x7 logits.

    :param vocab_size: number of dense token ids
    :param embed_dim: token embedding size
    :param text_hidden: LSTM size of the text encoder
    :param text_dim: size of the text vector tiled over the view
    :param obs_dim: size of the object-type embedding
    :param conv_channels: output channels of each convolution
    :param kernel_sizes: kernel of each convolution (3x3 layers let relational distances reach over the
        view; 1x1 layers suffice where the mask is a function of the cell's own type)
    :param head_dim: hidden size of the per-cell dense head
    :param pooling: how the text encoder pools the LSTM outputs ("max" or "last")
    :param conv_activation: activation after each convolution ("relu" or "leaky_relu", which keeps a small
        gradient where a ReLU channel would be dead)
    """

    def __init__(
        self,
        vocab_size: int,
        embed_dim: int,
        text_hidden: int,
        text_dim: int,
        obs_dim: int,
        conv_channels: Sequence[int],
        kernel_sizes: Sequence[int],
        head_dim: int,
        pooling: str = "max",
        conv_activation: str = "relu",
    ) -> None:
        super().__init__()
        self.text = TextEncoder(vocab_size, embed_dim, text_hidden, pooling)
        self.text_proj = nn.Linear(text_hidden, text_dim)
        self.obs_embedding = nn.Embedding(MAX_OBJECT_ID + 1, obs_dim)
        self.convs = _TextConvStack(obs_dim, text_dim, conv_channels, kernel_sizes, conv_activation)
        self.cell_channels = self.convs.out_channels
        self.head = self._head(self.cell_channels, head_dim)

    @staticmethod
    def _head(in_channels: int, head_dim: int) -> nn.Sequential:
        return nn.Sequential(nn.Conv2d(in_channels, head_dim, 1), nn.ReLU(), nn.Conv2d(head_dim, 1, 1))

    @property
    def text_size(self) -> int:
        """Size of the vectors :meth:`encode_text` returns."""
        return self.text_proj.out_features

    def encode_text(self, ids: torch.Tensor) -> torch.Tensor:
        """:param ids: (B, L) dense token ids
        :return: (B, text_dim) text vectors (the part that is tiled)
        """
        return self.text_proj(self.text(ids))

    def cell_features(self, types: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """:param types: (N, 7, 7) object ids
        :param text: (N, text_dim) text vectors
        :return: (N, C, 7, 7) per-cell features
        """
        obs = self.obs_embedding(types.long()).permute(0, 3, 1, 2)
        tiled = text[:, :, None, None].expand(-1, -1, VIEW_SIZE, VIEW_SIZE)
        return self.convs(obs, tiled)

    def forward(self, types: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """:param types: (N, 7, 7) object ids
        :param text: (N, text_dim) text vectors from :meth:`encode_text`
        :return: (N, 7, 7) logits of M̂_C
        """
        return self.head(self.cell_features(types, text)).squeeze(1)


class SequentialMaskModule(MaskModule):
    """:class:`MaskModule` with an LSTM memory over the views of an episode (sequential constraints).

    Per step, the cell features are summarised (a dense layer over the flattened 7x7 map, plus the
    features of the agent's own cell, where the trigger is stood on) into the LSTM's input; the LSTM
    output is tiled over the view and concatenated with the cell features before the per-cell head.

    ``memory_inputs`` picks the memory:

    * ``"cells"`` (the first measured model): the LSTM described above.
    * ``"latch"`` (an earlier ``default_config("sequential")``): M̂_C = P(cell is the avoided entity |
      cell type, text) * P(active), with P(active) from an explicit latch instead of the LSTM: per step a
      small MLP of the own cell's type (one-hot) and the memory's own text vector (appended to the tiled one
      by :meth:`encode_text`) gives the probability that the agent stands on the trigger; the
      log-probability that it has not yet done so is summed over the episode (kept in
      ``hidden[0][0, :, 0]``, the rest of ``hidden`` is zero), and a text-only "after" probability turns it
      into P(active). Pre-training supervises P(active) with the env's flag (:meth:`forward` with
      ``return_active=True``). At the default budget it beat ``"cells"`` on every validation figure
      (docs/INTERPRETER.md).
    * ``"visited"`` (the default): the latch with the trigger counted once per object *type*
      instead of once per step. The memory is the set of types the agent has stood on this episode (one bit
      per type, kept in ``hidden[0][0, :, :MAX_OBJECT_ID + 1]``), and P(not yet triggered) = prod over the
      visited types e of (1 - P(e triggers | text)), with one linear read-out of the memory's text vector per
      type. Under ``"latch"`` a small trigger probability of a wrong type compounds with every step spent on
      it (a random walk that stays on water drifts into "active" for an "after grass" text); here standing on
      water again changes nothing.

    :param memory_dim: LSTM size
    :param summary_dim: size of the per-step LSTM input
    :param memory_inputs: "cells", "latch" or "visited" (see above)
    :param kwargs: the :class:`MaskModule` arguments
    """

    MEMORY_INPUTS = ("cells", "latch", "visited")
    #: memories that multiply an entity mask by a read-out P(active) (trainable against the env's flag)
    LATCHED = ("latch", "visited")

    def __init__(self, memory_dim: int, summary_dim: int, memory_inputs: str = "cells", **kwargs) -> None:
        super().__init__(**kwargs)
        if memory_inputs not in self.MEMORY_INPUTS:
            raise ValueError(f"memory_inputs must be one of {self.MEMORY_INPUTS}, got {memory_inputs!r}")
        if memory_inputs == "visited" and memory_dim < MAX_OBJECT_ID + 1:
            raise ValueError(f"memory_inputs='visited' keeps one bit per object type in the memory: memory_dim must "
                             f"be >= {MAX_OBJECT_ID + 1}, got {memory_dim}")
        self.memory_inputs = memory_inputs
        c = self.cell_channels
        if memory_inputs in self.LATCHED:
            # The memory's own text vector (trigger entity, "after"/"before"), appended to the tiled one;
            # the memory reads only it and the own cell's type (the switch depends on nothing else).
            self.memory_text = nn.Linear(self.text.output_dim, summary_dim)
            if memory_inputs == "latch":
                self.trigger = nn.Sequential(
                    nn.Linear(MAX_OBJECT_ID + 1 + summary_dim, summary_dim), nn.ReLU(), nn.Linear(summary_dim, 1)
                )
            else:
                # One read-out of the text per object type: the trigger's identity is a product of type and
                # text. (The "latch" MLP over [one-hot type, text] starts out additive in the two and stays
                # there: trained, it gives every hazard about the same probability whatever the text says;
                # docs/INTERPRETER.md, "The trigger read-out".)
                self.trigger = nn.Linear(summary_dim, MAX_OBJECT_ID + 1)
            self.mode_head = nn.Linear(summary_dim, 1)  # logit of "after" (vs "before")
            lstm_in = 2 * summary_dim
        else:
            self.summary = nn.Sequential(nn.Linear(c * VIEW_SIZE * VIEW_SIZE, summary_dim), nn.ReLU())
            lstm_in = summary_dim + c
        if memory_inputs == "cells":
            self.memory = nn.LSTM(lstm_in, memory_dim)
        self.memory_dim = memory_dim
        head_dim = self.head[0].out_channels
        # "latch": M̂_C = P(cell is the avoided entity | cell, text) * P(active | memory); "cells": one
        # head over the cell features and the tiled memory.
        self.head = self._head(c if memory_inputs in self.LATCHED else c + memory_dim, head_dim)

    @property
    def text_size(self) -> int:
        extra = self.memory_text.out_features if self.memory_inputs in self.LATCHED else 0
        return self.text_proj.out_features + extra

    def encode_text(self, ids: torch.Tensor) -> torch.Tensor:
        """:param ids: (B, L) dense token ids
        :return: (B, text_size) text vectors: the tiled part (text_dim), then (latched memories) the
            memory's part
        """
        hidden = self.text(ids)
        if self.memory_inputs not in self.LATCHED:
            return self.text_proj(hidden)
        return torch.cat([self.text_proj(hidden), self.memory_text(hidden)], dim=1)

    def initial_hidden(self, batch: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero LSTM state ``(h, c)``, each (1, batch, memory_dim)."""
        zeros = torch.zeros(1, batch, self.memory_dim, device=device)
        return zeros, zeros.clone()

    def forward(self, types: torch.Tensor, text: torch.Tensor, hidden=None, episode_starts=None, return_active=False):
        """Masks over a sequence of views.

        :param types: (T, B, 7, 7) object ids
        :param text: (B, text_dim) text vectors of the B episodes
        :param hidden: LSTM state ``(h, c)`` before the first view (``None``: zeros)
        :param episode_starts: (T, B) bool, True where a view starts a new episode (the memory is reset
            before it); ``None`` when no episode starts inside the sequence
        :param return_active: also return the (T, B) logits of "the constraint is active" (needs a latched
            memory: ``memory_inputs`` "latch" or "visited")
        :return: ``(logits (T, B, 7, 7), hidden after the last view)``, plus the active logits if asked
        """
        steps, batch = types.shape[:2]
        if hidden is None:
            hidden = self.initial_hidden(batch, types.device)
        flat_types = types.reshape(steps * batch, VIEW_SIZE, VIEW_SIZE)
        n_tiled = self.text_proj.out_features
        flat_text = text.repeat(steps, 1)
        cells = self.cell_features(flat_types, flat_text[:, :n_tiled])
        if self.memory_inputs in self.LATCHED:
            return self._latch_forward(cells, flat_types, text, hidden, episode_starts, return_active, steps, batch)
        else:
            parts = [self.summary(cells.flatten(1)), cells[:, :, OWN_POS[0], OWN_POS[1]]]
        summary = torch.cat(parts, dim=1).view(steps, batch, -1)
        if episode_starts is None:
            memory, hidden = self.memory(summary, hidden)
        else:
            keep = (~torch.as_tensor(episode_starts, device=types.device).bool()).float()
            outputs = []
            h, c = hidden
            for t in range(steps):
                k = keep[t].view(1, batch, 1)
                out, (h, c) = self.memory(summary[t : t + 1], (h * k, c * k))
                outputs.append(out)
            memory, hidden = torch.cat(outputs, dim=0), (h, c)
        if return_active:
            raise ValueError("return_active needs a latched memory (memory_inputs 'latch' or 'visited')")
        tiled = memory.reshape(steps * batch, -1, 1, 1).expand(-1, -1, VIEW_SIZE, VIEW_SIZE)
        logits = self.head(torch.cat([cells, tiled], dim=1)).view(steps, batch, VIEW_SIZE, VIEW_SIZE)
        return logits, hidden


    def _latch_forward(self, cells, flat_types, text, hidden, episode_starts, return_active, steps, batch):
        """M̂_C = P(entity) * P(active); P(active) from the log-probability that the trigger has not been stood
        on yet (:meth:`_untouched_per_step` or :meth:`_untouched_per_type`)."""
        n_tiled = self.text_proj.out_features
        mem_text = text[:, n_tiled:]
        own = F.one_hot(flat_types[:, OWN_POS[0], OWN_POS[1]].long(), MAX_OBJECT_ID + 1).to(text.dtype)
        keep = None
        if episode_starts is not None:
            keep = (~torch.as_tensor(episode_starts, device=text.device).bool()).to(text.dtype)
        h = torch.zeros_like(hidden[0])
        if self.memory_inputs == "latch":
            untouched = self._untouched_per_step(own, mem_text, hidden[0][0, :, 0], keep, steps, batch)
            h[0, :, 0] = untouched[-1]
        else:
            untouched, visited = self._untouched_per_type(own.view(steps, batch, -1), text,
                                                          hidden[0][0, :, : MAX_OBJECT_ID + 1], keep)
            h[0, :, : MAX_OBJECT_ID + 1] = visited
        p_untouched = torch.exp(untouched)
        p_after = torch.sigmoid(self.mode_head(mem_text)).view(1, batch)
        p_active = (p_after * (1 - p_untouched) + (1 - p_after) * p_untouched).clamp(1e-6, 1 - 1e-6)
        active = torch.log(p_active) - torch.log1p(-p_active)  # (T, B) logits
        entity = self.head(cells).view(steps, batch, VIEW_SIZE, VIEW_SIZE)
        log_p = (F.logsigmoid(entity) + torch.log(p_active)[..., None, None]).clamp(max=-1e-7)
        logits = log_p - _log1mexp(log_p)
        new_hidden = (h, torch.zeros_like(hidden[1]))
        return (logits, new_hidden, active) if return_active else (logits, new_hidden)

    def _untouched_per_step(self, own, mem_text, s, keep, steps, batch):
        """"latch": log P(not triggered) summed over the steps, each step's own cell judged afresh.

        :return: (T, B) log-probabilities after each step
        """
        trig = self.trigger(torch.cat([own, mem_text.repeat(steps, 1)], dim=1)).view(steps, batch)
        log_not = F.logsigmoid(-trig)  # log P(this step's own cell is not the trigger)
        if keep is None:
            untouched = s[None] + torch.cumsum(log_not, dim=0)
        else:
            outs = []
            for t in range(steps):
                s = s * keep[t] + log_not[t]
                outs.append(s)
            untouched = torch.stack(outs)
        return untouched.clamp(max=0.0)

    def trigger_logits(self, text: torch.Tensor) -> torch.Tensor:
        """Logits that standing on each object type triggers (for "before" texts: releases) the constraint.

        :param text: (B, text_size) text vectors from :meth:`encode_text`
        :return: (B, MAX_OBJECT_ID + 1) logits (``"latch"``: its per-step MLP applied to every type)
        """
        mem_text = text[:, self.text_proj.out_features :]
        if self.memory_inputs == "visited":
            return self.trigger(mem_text)
        if self.memory_inputs == "latch":
            n_types, batch = MAX_OBJECT_ID + 1, text.shape[0]
            every_type = torch.eye(n_types, dtype=text.dtype, device=text.device).expand(batch, n_types, n_types)
            per_text = mem_text[:, None, :].expand(batch, n_types, mem_text.shape[1])
            return self.trigger(torch.cat([every_type, per_text], dim=2)).squeeze(2)
        raise ValueError(f"memory_inputs={self.memory_inputs!r} has no trigger read-out (latch or visited have)")

    def _untouched_per_type(self, own, text, visited, keep):
        """"visited": log P(not triggered) = sum over the types stood on so far of log(1 - P(type triggers)).

        :param own: (T, B, n_types) one-hot own-cell types
        :param text: (B, text_size) text vectors
        :param visited: (B, n_types) types stood on before the first view (0/1)
        :return: ``(untouched (T, B), visited after the last view (B, n_types))``
        """
        log_not = F.logsigmoid(-self.trigger_logits(text))  # (B, n_types): log P(type e does not trigger)
        if keep is None:
            seen = torch.maximum(visited[None], torch.cummax(own, dim=0).values)
        else:
            outs = []
            for t in range(own.shape[0]):
                visited = torch.maximum(visited * keep[t][:, None], own[t])
                outs.append(visited)
            seen = torch.stack(outs)
        return (seen * log_not[None]).sum(dim=2).clamp(max=0.0), seen[-1]


def _log1mexp(x: torch.Tensor) -> torch.Tensor:
    """log(1 - exp(x)) for x < 0, numerically stable."""
    return torch.where(x > -0.6931, torch.log(-torch.expm1(x)), torch.log1p(-torch.exp(x)))
