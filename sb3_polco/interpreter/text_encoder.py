"""Text encoders of the constraint interpreter: an LSTM over token vectors (paper appendix A.2).

- ``"default"`` (:class:`TextEncoder`): token vectors from an embedding table learnt in Stage 1 on the vocabulary of
  the train texts; a word outside it is ``UNK``.
- ``"minilm"`` (:class:`PretrainedTextEncoder`): the contextual wordpiece vectors of a frozen pre-trained sentence
  model (:mod:`.sentence_model`), which has read words no train text holds ("magma", "puddle").
"""

from __future__ import annotations

import torch
from torch import nn

from sb3_polco.interpreter.sentence_model import FEATURE_DIM, shared_model

#: the names ``InterpreterConfig.text_encoder`` and ``polco pretrain --text-encoder`` take
TEXT_ENCODERS = ("default", "minilm")


def _pool(out: torch.Tensor, lengths: torch.Tensor, pooling: str) -> torch.Tensor:
    """(B, T, H) LSTM outputs -> (B, H): the output at the last real token, or the maximum over the real tokens."""
    steps = out.shape[1]
    if pooling == "max":
        real = torch.arange(steps, device=out.device)[None] < lengths.clamp(min=1)[:, None]
        return out.masked_fill(~real[..., None], float("-inf")).max(dim=1).values
    return out[torch.arange(len(out), device=out.device), (lengths - 1).clamp(min=0)]


def _check_pooling(pooling: str) -> None:
    if pooling not in ("last", "max"):
        raise ValueError(f"pooling={pooling!r}; expected 'last' or 'max'")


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
        _check_pooling(pooling)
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
        out, _ = self.lstm(self.embedding(ids[:, :steps]))
        return _pool(out, lengths, self.pooling)


class PretrainedTextEncoder(nn.Module):
    """:class:`TextEncoder`'s LSTM over the frozen token vectors of all-MiniLM-L6-v2 instead of a learnt embedding.

    The sentence model is not a submodule (its weights stay out of the state dict and the optimiser); its vectors
    of a text are computed once per process and cached (:class:`~.sentence_model.FrozenSentenceModel`). In training
    mode the vectors pass a dropout, which stands in for the default encoder's word dropout (a word dropped from
    the input would need the text encoded again).

    :param hidden_dim: LSTM size (= size of the text vector)
    :param pooling: "last" or "max"
    :param dropout: dropout probability on the token vectors in training mode
    """

    def __init__(self, hidden_dim: int, pooling: str = "max", dropout: float = 0.1) -> None:
        super().__init__()
        _check_pooling(pooling)
        self.pooling = pooling
        self.dropout = nn.Dropout(dropout)
        self.lstm = nn.LSTM(FEATURE_DIM, hidden_dim, batch_first=True)
        self.hidden_dim = hidden_dim
        self.output_dim = hidden_dim

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        """:param ids: (B, L) wordpiece ids (:meth:`~.sentence_model.FrozenSentenceModel.wordpiece_ids`)
        :return: (B, output_dim) text vectors
        """
        features, lengths = shared_model().token_features(ids)
        out, _ = self.lstm(self.dropout(features))
        return _pool(out, lengths, self.pooling)


def make_text_encoder(name: str, vocab_size: int, embed_dim: int, hidden_dim: int, pooling: str) -> nn.Module:
    """The text encoder called ``name`` (one of :data:`TEXT_ENCODERS`)."""
    if name == "default":
        return TextEncoder(vocab_size, embed_dim, hidden_dim, pooling)
    if name == "minilm":
        return PretrainedTextEncoder(hidden_dim, pooling)
    raise ValueError(f"text_encoder={name!r}; expected one of {', '.join(TEXT_ENCODERS)}")
