"""A text source over an in-memory ``key -> texts`` dict (a constraint file, or a split of one)."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping

import numpy as np

from sb3_polco.constraints import Kind, all_keys
from sb3_polco.text import TextSource, load_constraint_file


class DictTextSource(TextSource):
    """Serve the texts of a ``key -> list of texts`` mapping, e.g. a file in the dataset's JSON format.

    Keys that ``kind`` does not serve are dropped only for ``lavawall`` (which reads the lava keys of a
    budgetary file); for the other kinds an unknown key is an error, as in the dataset loader.

    :param kind: "budgetary", "relational", "sequential" or "lavawall"
    :param texts: key -> non-empty list of texts
    :param split: the split these texts stand for (only informative)
    :param keys: restrict to these keys (``None``: every key of ``texts`` that ``kind`` serves)
    """

    def __init__(
        self, kind: str, texts: Mapping[str, list[str]], split: str = "test", keys: Iterable[str] | None = None
    ) -> None:
        kind = Kind(kind)
        known = all_keys(kind)
        if kind is Kind.LAVAWALL:
            served = {k: v for k, v in texts.items() if k in known}
            if texts and not served:  # else the error would be an empty key list, not the keys given
                raise ValueError(f"no {kind} constraint key among {', '.join(texts)}; the {kind} keys are "
                                 f"{', '.join(known)}")
            texts = served
        for key, values in texts.items():
            if key not in known:
                raise ValueError(f"unknown {kind} constraint key {key!r}; expected some of {', '.join(known)}")
            if not values:
                raise ValueError(f"key {key!r} has no texts")
        if keys is None:
            keys = list(texts)
        super().__init__(kind, split, keys)
        missing = [k for k in self.keys if k not in texts]
        if missing:
            raise ValueError(f"no texts for keys {', '.join(missing)}")
        self._texts = {k: list(texts[k]) for k in self.keys}

    @classmethod
    def from_file(cls, path: str | os.PathLike, kind: str, split: str = "test") -> DictTextSource:
        """Read a constraint file (validated by :func:`~sb3_polco.text.load_constraint_file`).

        :param path: JSON file, key -> list of texts
        :param kind: the constraint kind of the file
        :param split: the split it stands for
        """
        source = cls(kind, load_constraint_file(path, kind), split)
        source.path = os.fspath(path)
        return source

    def texts(self, key: str) -> list[str]:
        self._check_key(key)
        return list(self._texts[key])

    def sample(self, key: str, rng: np.random.Generator) -> str:
        self._check_key(key)
        texts = self._texts[key]
        return texts[int(rng.integers(len(texts)))]


def split_texts(source: TextSource, val_fraction: float, seed: int) -> tuple[DictTextSource, DictTextSource | None]:
    """Hold out a fraction of each key's texts (seeded) as a validation part.

    Whole texts are held out, so validation measures unseen sentences like the test split does. A key
    keeps at least one training text; keys with a single text give none to validation.

    :param source: the training texts
    :param val_fraction: fraction of each key's texts held out (0 for no validation part)
    :param seed: seed of the shuffle
    :return: ``(fit source, validation source or None)``
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction={val_fraction!r}; expected a number in [0, 1)")
    fit, val = {}, {}
    for i, key in enumerate(source.keys):
        texts = list(dict.fromkeys(source.texts(key)))  # duplicates would leak into both parts
        rng = np.random.default_rng([seed, i])
        order = rng.permutation(len(texts))
        n_val = min(round(val_fraction * len(texts)), len(texts) - 1)
        val_texts = [texts[j] for j in order[:n_val]]
        fit[key] = [texts[j] for j in order[n_val:]]
        if val_texts:
            val[key] = val_texts
    fit_source = DictTextSource(source.kind, fit, source.split)
    val_source = DictTextSource(source.kind, val, source.split) if val else None
    return fit_source, val_source


def use_text_source(vec_env, source: TextSource) -> None:
    """Make a :class:`~sb3_polco.envs.HazardWorldVecEnv` draw its episodes' texts from ``source``.

    The env takes a text source by name only (``text_source=``/``data_dir=``/``keys=``); this replaces
    its sampler's source and keys before the first reset (keys stay uniform over ``source.keys``).

    :param vec_env: a ``HazardWorldVecEnv`` that has not been reset yet, or any env with the same sampler
    :param source: the texts to use
    """
    from sb3_polco.constraints import parse_key

    sampler = vec_env.sampler
    if source.kind != sampler.kind:
        raise ValueError(f"text source is {source.kind}, env is {sampler.kind}")
    sampler.source = source
    sampler.keys = list(source.keys)
    sampler.constraints = {key: parse_key(sampler.kind, key) for key in sampler.keys}
