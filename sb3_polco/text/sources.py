"""Where constraint texts come from: the crowd-sourced files, or the synthetic generator.

The crowd-sourced Hazard World texts are read from a data folder that is never part of the
repository: the ``data_dir`` argument (``--data-dir`` on the command line), else the environment
variable ``POLCO_DATA_DIR``. Without either, :func:`make_text_source` falls back to the
project's own paraphrase generator (:class:`~sb3_polco.text.synthetic.SyntheticTextSource`) so
everything runs on a fresh machine.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from sb3_polco.constraints import Kind, all_keys
from sb3_polco.text.base import SPLITS, TextSource, check_split
from sb3_polco.text.synthetic import SyntheticTextSource
from sb3_polco.text.tokenizer import is_word, tokenize

ENV_VAR = "POLCO_DATA_DIR"
SOURCES = ("auto", "crowd", "synthetic")

_HOW_TO = f"pass --data-dir (or data_dir=) or set the environment variable {ENV_VAR}, e.g. {ENV_VAR}=../shared/hazardworld"


class TextDataError(ValueError):
    """A constraint file that is not in the dataset's format (the message names the file)."""


def resolve_data_dir(data_dir: str | os.PathLike | None = None) -> Path | None:
    """The data folder: ``data_dir`` if given, else ``$POLCO_DATA_DIR``, else ``None``.

    :param data_dir: an explicit folder (empty string counts as not given)
    """
    if data_dir is not None and str(data_dir) != "":
        return Path(data_dir).expanduser()
    env = os.environ.get(ENV_VAR, "")
    return Path(env).expanduser() if env else None


def require_data_dir(data_dir: str | os.PathLike | None = None) -> Path:
    """Like :func:`resolve_data_dir`, but the folder must be given and exist.

    :param data_dir: an explicit folder
    :raises FileNotFoundError: saying how to point at the folder
    """
    path = resolve_data_dir(data_dir)
    if path is None:
        raise FileNotFoundError(f"the crowd-sourced constraint texts are needed but no data folder is set: {_HOW_TO}")
    if not path.is_dir():
        raise FileNotFoundError(f"constraint data folder {str(path)!r} does not exist or is not a folder: {_HOW_TO}")
    return path


def data_file(kind: str, split: str, data_dir: str | os.PathLike | None = None) -> Path:
    """Path of the dataset file that serves ``kind`` (lavawall uses the budgetary file).

    :param kind: constraint kind
    :param split: "train" or "test"
    :param data_dir: the data folder (see :func:`require_data_dir`)
    """
    file_kind = Kind(kind).texts
    return require_data_dir(data_dir) / f"{file_kind}-{check_split(split)}.json"


def load_constraint_file(path: str | os.PathLike, kind: str) -> dict[str, list[str]]:
    """Read and validate one file in the dataset's format (a JSON object: key -> list of texts).

    Every key of ``kind`` must be present, no other key may appear, and each value must be a
    non-empty list of non-empty strings. Texts are returned as written (duplicates, spelling and
    known mislabels of the real data are kept).

    :param path: the JSON file
    :param kind: the kind whose keys the file holds ("lavawall" reads a budgetary file)
    :raises FileNotFoundError: the file is missing
    :raises TextDataError: the content is malformed (names the file and what is wrong)
    """
    path = Path(path)
    file_kind = Kind(kind).texts
    expected = all_keys(file_kind)
    if not path.is_file():
        raise FileNotFoundError(f"constraint file {str(path)!r} not found")
    def refuse_duplicates(pairs):
        seen = {}
        for key, value in pairs:
            if key in seen:
                raise TextDataError(f"{path}: key {key!r} appears twice (a JSON object's keys must be unique)")
            seen[key] = value
        return seen

    try:
        # utf-8-sig: a byte-order mark, as some editors write one, is not part of the text.
        data = json.loads(path.read_text(encoding="utf-8-sig"), object_pairs_hook=refuse_duplicates)
    except json.JSONDecodeError as err:
        raise TextDataError(f"{path}: not valid JSON: {err.msg} at line {err.lineno} column {err.colno}") from err
    except UnicodeDecodeError as err:
        raise TextDataError(f"{path}: not UTF-8 text: {err}") from err
    if not isinstance(data, dict):
        raise TextDataError(f"{path}: expected a JSON object mapping keys to lists of texts, got {type(data).__name__}")
    for key, texts in data.items():
        if key not in expected:
            raise TextDataError(f"{path}: unknown {file_kind} key {key!r}; expected keys {', '.join(expected)}")
        if not isinstance(texts, list) or not texts:
            raise TextDataError(f"{path}: key {key!r} must map to a non-empty list of texts")
        for i, text in enumerate(texts):
            if not isinstance(text, str) or not text.strip():
                raise TextDataError(f"{path}: key {key!r}, index {i}: expected a non-empty string, got {text!r}")
            if not any(is_word(token) for token in tokenize(text)):
                raise TextDataError(f"{path}: key {key!r}, index {i}: the text {text!r} has no words")
    missing = [key for key in expected if key not in data]
    if missing:
        raise TextDataError(f"{path}: missing {file_kind} keys {', '.join(missing)}")
    return data


class CrowdTextSource(TextSource):
    """The crowd-sourced texts of the Hazard World benchmark (Yang et al.), one file per kind and split.

    Reads ``{kind}-{split}.json`` from the data folder; ``lavawall`` reads the budgetary file and
    serves its lava keys only. The file is validated on load (:func:`load_constraint_file`).

    :param kind: "budgetary", "relational", "sequential" or "lavawall"
    :param split: "train" or "test"
    :param data_dir: the data folder; else ``$POLCO_DATA_DIR`` (error if neither)
    :param keys: restrict to these keys (``None``: all keys of ``kind``)
    """

    def __init__(
        self,
        kind: str,
        split: str = "train",
        data_dir: str | os.PathLike | None = None,
        keys: Iterable[str] | None = None,
    ) -> None:
        super().__init__(kind, split, keys)
        #: the file the texts were read from
        self.path = data_file(kind, split, data_dir)
        data = load_constraint_file(self.path, kind)
        self._texts = {key: list(data[key]) for key in self.keys}

    def texts(self, key: str) -> list[str]:
        """The texts of ``key`` as written in the file (a copy).

        :param key: one of :attr:`keys`
        """
        self._check_key(key)
        return list(self._texts[key])

    def sample(self, key: str, rng: np.random.Generator) -> str:
        """A text of ``key``, uniform over the file's texts for that key.

        :param key: one of :attr:`keys`
        :param rng: the random generator
        """
        self._check_key(key)
        texts = self._texts[key]
        return texts[int(rng.integers(len(texts)))]

    def __len__(self) -> int:
        return sum(len(self._texts[key]) for key in self.keys)


def describe_texts(source: TextSource) -> str:
    """Where a source's texts come from, split aside: ``"crowd:<data folder>"`` or ``"synthetic"`` (what a model
    records about its training texts, and what an evaluation compares it with)."""
    if isinstance(source, CrowdTextSource):
        return f"crowd:{source.path.parent.resolve()}"
    return "synthetic" if isinstance(source, SyntheticTextSource) else type(source).__name__


def make_text_source(
    kind: str,
    split: str = "train",
    data_dir: str | os.PathLike | None = None,
    source: str = "auto",
    keys: Iterable[str] | None = None,
) -> TextSource:
    """Pick a text source.

    :param kind: "budgetary", "relational", "sequential" or "lavawall"
    :param split: "train" or "test"
    :param data_dir: the data folder of the crowd-sourced files (else ``$POLCO_DATA_DIR``)
    :param source: "auto" (crowd if a data folder resolves, else synthetic), "crowd" (the data
        folder is required) or "synthetic"
    :param keys: restrict to these keys (``None``: all keys of ``kind``)
    """
    if source not in SOURCES:
        raise ValueError(f"unknown text source {source!r}; expected one of {', '.join(SOURCES)}")
    check_split(split)
    if source == "crowd" or (source == "auto" and resolve_data_dir(data_dir) is not None):
        return CrowdTextSource(kind, split, data_dir=data_dir, keys=keys)
    return SyntheticTextSource(kind, split, keys=keys)


__all__ = [
    "ENV_VAR",
    "SOURCES",
    "SPLITS",
    "CrowdTextSource",
    "SyntheticTextSource",
    "TextDataError",
    "TextSource",
    "data_file",
    "describe_texts",
    "load_constraint_file",
    "make_text_source",
    "require_data_dir",
    "resolve_data_dir",
]
