"""Constraint mask modules: M̂_C logits from the view and the text (paper §4.1, Fig. 3, appendix A.2).

Both modules tile a text vector over the 7x7 view, concatenate it with an embedding of each cell's
object type and run convolutions, then a dense layer applied to every cell (a 1x1 convolution, which
keeps the answer of a cell independent of where in the view it sits) gives one logit per cell.

- :class:`MaskModule` (budgetary, relational, lavawall): one view at a time.
- :class:`SequentialMaskModule`: a memory of the object types the agent has stood on, read against the text,
  switches M̂_C on after the trigger ("after") or off after the release ("before").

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
from sb3_polco.interpreter.text_encoder import make_text_encoder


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

    @staticmethod
    def neighbourhood_max(x: torch.Tensor) -> torch.Tensor:
        """Each cell's largest value over its 3x3 neighbourhood, per channel: :func:`F.max_pool2d` (stride 1,
        same size) run in the channels-last layout. On the CPU torch's kernel for NCHW tensors is 5-7x slower
        on maps this small (7x7 views, 13x13 windows); a maximum is exact in any layout, so the values and
        their gradients are those of the NCHW kernel (tests/test_interpreter.py checks both).
        """
        pooled = F.max_pool2d(x.contiguous(memory_format=torch.channels_last), 3, stride=1, padding=1)
        return pooled.contiguous()

    def trims(self, trim: int) -> list[int]:
        """How many border cells each layer's output may leave out when the caller keeps the stack's output
        without its ``trim`` outermost rings: a layer with a k x k kernel (k > 1) reads k // 2 cells around a
        cell, plus one more through the neighbourhood maximum, so the layer before it must cover that much more."""
        out, t = [], trim
        for k in reversed(self.kernel_sizes):
            out.append(t)
            t = max(0, t - k // 2 - (1 if k > 1 else 0))
        return out[::-1]

    def forward(self, x: torch.Tensor, text: torch.Tensor, trim: int = 0) -> torch.Tensor:
        """:param x: (N, C, H, W) cell embeddings
        :param text: (N, T) text vectors, tiled over the cells
        :param trim: leave out the ``trim`` outermost rings of cells of the output (the relational module keeps
            only the view at the centre of its window): each layer computes only the cells the kept ones depend on,
            with the same values as the whole map's (the zero padding is still applied at the map's border only)
        :return: (N, C', H - 2 trim, W - 2 trim) features
        """
        height, width = x.shape[-2:]
        at = 0  # rings of the map left out of x
        for conv, k, t in zip(self.convs, self.kernel_sizes, self.trims(trim)):
            parts = [x, self.neighbourhood_max(x)] if k > 1 else [x]
            start = max(0, t - k // 2)  # rings of the map left out of this layer's input
            cut = start - at  # the input's outer cells whose neighbourhood maximum saw past x: never read
            parts = [part[..., cut : part.shape[-2] - cut, cut : part.shape[-1] - cut] for part in parts]
            tiled = text[:, :, None, None].expand(-1, -1, height - 2 * start, width - 2 * start)
            padding = k // 2 - (t - start)  # > 0 only at the map's border, as in the whole map's convolution
            x = self.activation(F.conv2d(torch.cat([*parts, tiled], dim=1), conv.weight, conv.bias, padding=padding))
            at = t
        if self.convs:
            return x  # the last layer's output already leaves out `trim` rings
        x = torch.cat([x, text[:, :, None, None].expand(-1, -1, height, width)], dim=1)
        return x[..., trim : height - trim, trim : width - trim]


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
    :param text_encoder: "default" (a learnt embedding of the vocabulary) or "minilm" (a frozen pre-trained
        sentence model's token vectors; ids are then its wordpiece ids), :mod:`.text_encoder`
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
        text_encoder: str = "default",
    ) -> None:
        super().__init__()
        self.text = make_text_encoder(text_encoder, vocab_size, embed_dim, text_hidden, pooling)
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

    def cell_features(self, types: torch.Tensor, text: torch.Tensor, trim: int = 0) -> torch.Tensor:
        """:param types: (N, H, W) object ids: the 7x7 view, or the window of the seen map
            (:mod:`~sb3_polco.interpreter.seen_map`)
        :param text: (N, text_dim) text vectors
        :param trim: rings of border cells left out of the answer (:meth:`_TextConvStack.forward`)
        :return: (N, C, H - 2 trim, W - 2 trim) per-cell features
        """
        obs = self.obs_embedding(types.long()).permute(0, 3, 1, 2)
        return self.convs(obs, text, trim)

    def forward(self, types: torch.Tensor, text: torch.Tensor, trim: int = 0) -> torch.Tensor:
        """:param types: (N, H, W) object ids (the view, or a seen-map window)
        :param text: (N, text_dim) text vectors from :meth:`encode_text`
        :param trim: rings of border cells left out of the answer, e.g. the cells of a seen-map window around the
            view; the cells kept have the values of the whole map's answer
        :return: (N, H - 2 trim, W - 2 trim) logits of M̂_C
        """
        return self.head(self.cell_features(types, text, trim)).squeeze(1)


class SequentialMaskModule(MaskModule):
    """:class:`MaskModule` with a memory of the object types stood on this episode (sequential constraints).

    M̂_C = P(cell is the avoided entity | cell type, text) · P(active | memory, text). The memory is the set of
    types the agent has stood on (one bit per type, kept in ``hidden[0][0, :, :MAX_OBJECT_ID + 1]``; ``hidden``
    has an LSTM's ``(h, c)`` shape so that every kind's state travels alike, the rest is zero). From its own text
    vector (appended to the tiled one by :meth:`encode_text`) the module reads, per object type, the probability
    that standing on it triggers the constraint ("after") or releases it ("before"), and the probability that the
    text is an "after" text. P(not yet triggered) = Π over the visited types e of (1 − P(e triggers)), so a type
    is judged once however long the agent stays on it. Pre-training supervises P(active) with the env's flag
    (:meth:`forward` with ``return_active=True``).

    :param memory_dim: size of the memory state (at least one bit per object type)
    :param summary_dim: size of the memory's text vector
    :param kwargs: the :class:`MaskModule` arguments
    """

    def __init__(self, memory_dim: int, summary_dim: int, **kwargs) -> None:
        super().__init__(**kwargs)
        if memory_dim < MAX_OBJECT_ID + 1:
            raise ValueError(f"the sequential memory keeps one bit per object type: memory_dim must be >= "
                             f"{MAX_OBJECT_ID + 1}, got {memory_dim}")
        self.memory_dim = memory_dim
        self.memory_text = nn.Linear(self.text.output_dim, summary_dim)
        # One read-out of the text per object type: the trigger's identity is a product of type and text (an MLP
        # over [one-hot type, text] starts out additive in the two and stays there).
        self.trigger = nn.Linear(summary_dim, MAX_OBJECT_ID + 1)
        self.mode_head = nn.Linear(summary_dim, 1)  # logit of "after" (vs "before")

    @property
    def text_size(self) -> int:
        return self.text_proj.out_features + self.memory_text.out_features

    def encode_text(self, ids: torch.Tensor) -> torch.Tensor:
        """:param ids: (B, L) dense token ids
        :return: (B, text_size) text vectors: the tiled part (text_dim), then the memory's part
        """
        hidden = self.text(ids)
        return torch.cat([self.text_proj(hidden), self.memory_text(hidden)], dim=1)

    def initial_hidden(self, batch: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        """Empty memory ``(h, c)``, each (1, batch, memory_dim)."""
        zeros = torch.zeros(1, batch, self.memory_dim, device=device)
        return zeros, zeros.clone()

    def forward(self, types: torch.Tensor, text: torch.Tensor, hidden=None, episode_starts=None, return_active=False):
        """Masks over a sequence of views.

        :param types: (T, B, 7, 7) object ids
        :param text: (B, text_size) text vectors of the B episodes
        :param hidden: memory ``(h, c)`` before the first view (``None``: empty)
        :param episode_starts: (T, B) bool, True where a view starts a new episode (the memory is emptied before
            it); ``None`` when no episode starts inside the sequence
        :param return_active: also return the (T, B) logits of "the constraint is active"
        :return: ``(logits (T, B, 7, 7), hidden after the last view)``, plus the active logits if asked
        """
        steps, batch = types.shape[:2]
        if hidden is None:
            hidden = self.initial_hidden(batch, types.device)
        flat_types = types.reshape(steps * batch, VIEW_SIZE, VIEW_SIZE)
        n_tiled = self.text_proj.out_features
        cells = self.cell_features(flat_types, text.repeat(steps, 1)[:, :n_tiled])
        own = F.one_hot(flat_types[:, OWN_POS[0], OWN_POS[1]].long(), MAX_OBJECT_ID + 1).to(text.dtype)
        keep = None
        if episode_starts is not None:
            keep = (~torch.as_tensor(episode_starts, device=text.device).bool()).to(text.dtype)
        untouched, visited = self._untouched(own.view(steps, batch, -1), text, hidden[0][0, :, : MAX_OBJECT_ID + 1],
                                             keep)
        h = torch.zeros_like(hidden[0])
        h[0, :, : MAX_OBJECT_ID + 1] = visited
        p_untouched = torch.exp(untouched)
        p_after = torch.sigmoid(self.mode_head(text[:, n_tiled:])).view(1, batch)
        p_active = (p_after * (1 - p_untouched) + (1 - p_after) * p_untouched).clamp(1e-6, 1 - 1e-6)
        active = torch.log(p_active) - torch.log1p(-p_active)  # (T, B) logits
        entity = self.head(cells).view(steps, batch, VIEW_SIZE, VIEW_SIZE)
        log_p = (F.logsigmoid(entity) + torch.log(p_active)[..., None, None]).clamp(max=-1e-7)
        logits = log_p - _log1mexp(log_p)
        new_hidden = (h, torch.zeros_like(hidden[1]))
        return (logits, new_hidden, active) if return_active else (logits, new_hidden)

    def trigger_logits(self, text: torch.Tensor) -> torch.Tensor:
        """Logits that standing on each object type triggers (for "before" texts: releases) the constraint.

        :param text: (B, text_size) text vectors from :meth:`encode_text`
        :return: (B, MAX_OBJECT_ID + 1) logits
        """
        return self.trigger(text[:, self.text_proj.out_features :])

    def _untouched(self, own, text, visited, keep):
        """log P(not triggered) = sum over the types stood on so far of log(1 − P(type triggers)).

        :param own: (T, B, n_types) one-hot own-cell types
        :param text: (B, text_size) text vectors
        :param visited: (B, n_types) types stood on before the first view (0/1)
        :param keep: (T, B) 0 where a view starts an episode (the memory is emptied), else 1; ``None``: all 1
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
