"""Text encoder of the constraint interpreter: token embedding + LSTM (paper appendix A.2)."""

from __future__ import annotations

import torch
from torch import nn


class TextEncoder(nn.Module):
    """Embed dense token ids and run an LSTM; the text vector is the LSTM output at the last real token
    (``pooling="last"``) or the element-wise maximum of the outputs over the real tokens (``"max"``).

    Ids are the :class:`~sb3_polco.text.Vocabulary` ids (``PAD`` = 0, ``UNK`` = 1), padded at the end.
    Only the longest text of the batch sets the number of LSTM steps, so the env's 64 slots cost nothing
    when texts are short. A text of only padding (no token at all) is read as a single padding token.

    :param vocab_size: number of dense ids (vocabulary size including PAD and UNK)
    :param embed_dim: token embedding size
    :param hidden_dim: LSTM size (= size of the text vector)
    :param pooling: "last" or "max" (max-pooling passes gradient to every token directly, which makes
        the mask module pick up the entity word much sooner in training)
    """

    def __init__(self, vocab_size: int, embed_dim: int, hidden_dim: int, pooling: str = "last") -> None:
        super().__init__()
        if pooling not in ("last", "max"):
            raise ValueError(f"pooling={pooling!r}; expected 'last' or 'max'")
        self.pooling = pooling
        self.embedding = nn.Embedding(vocab_size, embed_dim, padding_idx=0)
        self.lstm = nn.LSTM(embed_dim, hidden_dim, batch_first=True)
        self.hidden_dim = hidden_dim
        self.output_dim = hidden_dim

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        """:param ids: (B, L) int64 dense ids
        :return: (B, output_dim) text vectors
        """
        lengths = (ids != 0).sum(dim=1)
        steps = max(int(lengths.max()) if len(ids) else 1, 1)
        embedded = self.embedding(ids[:, :steps])
        out, _ = self.lstm(embedded)
        if self.pooling == "max":
            real = torch.arange(steps, device=ids.device)[None] < lengths.clamp(min=1)[:, None]
            return out.masked_fill(~real[..., None], float("-inf")).max(dim=1).values
        return out[torch.arange(len(ids), device=ids.device), (lengths - 1).clamp(min=0)]
