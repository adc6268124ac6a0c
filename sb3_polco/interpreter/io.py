"""Save and load a :class:`~sb3_polco.interpreter.model.ConstraintInterpreter` as one file.

The file is a ``torch.save`` of a plain dict (tensors, dicts, lists, str, int, float only), so it loads
with ``torch.load(path, weights_only=True)``::

    {"format": "sb3_polco.constraint_interpreter", "version": 1, "kind": str,
     "config": InterpreterConfig.to_dict(), "vocabulary": Vocabulary.to_dict(),
     "tokenizer": HashingTokenizer.to_dict(), "state_dict": {name: tensor}, "info": {...}}

It is written to a temporary file in the target folder and moved into place with ``os.replace``, so a
crash never leaves a half-written model behind.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from sb3_polco.constraints import Kind
from sb3_polco.interpreter.model import ConstraintInterpreter, InterpreterConfig
from sb3_polco.interpreter.sentence_model import SentenceModelError
from sb3_polco.text import HashingTokenizer, Vocabulary
from sb3_polco.utils import replace_atomically

FORMAT = "sb3_polco.constraint_interpreter"
VERSION = 1


class InterpreterFileError(ValueError):
    """A model file that cannot be used (the message names the file and the problem)."""


def save_interpreter(model: ConstraintInterpreter, path: str | os.PathLike, info: dict[str, Any] | None = None) -> Path:
    """Write ``model`` to ``path`` atomically.

    :param model: the interpreter
    :param path: destination file (its folder is created)
    :param info: extra JSON-like facts to keep (training settings, validation metrics)
    :return: the path written
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "kind": model.kind.value,
        "config": model.config.to_dict(),
        "vocabulary": model.vocabulary.to_dict(),
        "tokenizer": HashingTokenizer(model.config.mission_length, model.config.n_buckets).to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "info": _plain(dict(info or {})),
    }
    return replace_atomically(path, lambda tmp: torch.save(payload, tmp))


def _plain(value: Any) -> Any:
    """``value`` with every :class:`~sb3_polco.constraints.Kind` (a str subclass) as a plain str, which
    ``torch.load(weights_only=True)`` accepts."""
    if isinstance(value, Kind):
        return value.value
    if isinstance(value, dict):
        return {_plain(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    return value


def read_payload(path: str | os.PathLike) -> dict[str, Any]:
    """The checked dict of a model file (no model built).

    :param path: the file
    :raises FileNotFoundError: no such file
    :raises InterpreterFileError: not a readable interpreter file
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"interpreter model file {str(path)!r} not found")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types on corrupt input (pickle, zip, EOF, runtime)
        # torch's own message runs to several lines (how to load without weights_only): kept as the cause
        raise InterpreterFileError(f"{path} is not an interpreter file ({_unreadable(path, err)})") from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InterpreterFileError(f"{path}: not a constraint interpreter file (no {FORMAT!r} format tag)")
    if payload.get("version") != VERSION:
        raise InterpreterFileError(f"{path}: interpreter file version {payload.get('version')!r}; this code reads {VERSION}")
    missing = [k for k in ("kind", "config", "vocabulary", "tokenizer", "state_dict") if k not in payload]
    if missing:
        raise InterpreterFileError(f"{path}: interpreter file lacks {', '.join(missing)}")
    damaged = [k for k in ("config", "vocabulary", "tokenizer", "state_dict") if not isinstance(payload[k], dict)]
    if damaged:
        raise InterpreterFileError(f"{path}: damaged interpreter file: its {', '.join(damaged)} is not a dict")
    return payload


def _unreadable(path: Path, err: Exception) -> str:
    """Why ``torch.load(weights_only=True)`` could not read ``path``, in a few words."""
    if isinstance(err, pickle.UnpicklingError) and zipfile.is_zipfile(path):
        return "a torch file holding other objects than tensors and plain data, which are not loaded"
    return "not a torch file, or a damaged one"


def _first_line(err: Exception) -> str:
    return (str(err).strip().splitlines() or [type(err).__name__])[0]


def _mismatch(model: ConstraintInterpreter, state_dict: dict) -> str:
    """How a saved ``state_dict`` differs from the weights of ``model``, in one line with an example of each."""
    expected = model.state_dict()
    missing = [k for k in expected if k not in state_dict]
    unexpected = [k for k in state_dict if k not in expected]
    reshaped = [k for k in expected if k in state_dict and getattr(state_dict[k], "shape", None) != expected[k].shape]
    counts = f"{len(missing)} missing and {len(unexpected)} unexpected weights"
    counts += f", {len(reshaped)} of another shape" if reshaped else ""
    examples = ([f"missing {k}" for k in missing[:1]] + [f"unexpected {k}" for k in unexpected[:1]]
                + [f"{k} {_shape(state_dict[k])} instead of {tuple(expected[k].shape)}" for k in reshaped[:1]])
    return counts + (f", e.g. {'; '.join(examples)}" if examples else "")


def _shape(value: Any) -> str:
    shape = getattr(value, "shape", None)
    return type(value).__name__ if shape is None else str(tuple(shape))


def payload_members(payload: dict[str, Any]) -> int:
    """The number of models in the interpreter a :func:`read_payload` dict holds (1 for a single model)."""
    return payload["config"].get("members", 1)


def recorded_text_source(info: dict[str, Any]) -> str | None:
    """The text source a file's ``info`` names; ensembles pre-trained before their report named it carry it in
    their members' reports."""
    return info.get("text_source") or (info.get("members") or [{}])[0].get("text_source")


def load_interpreter(
    path: str | os.PathLike, kind: str | None = None, device: str | torch.device = "cpu"
) -> ConstraintInterpreter:
    """Load an interpreter saved by :func:`save_interpreter`, in eval mode.

    :param path: the file
    :param kind: if given, the file must hold an interpreter of this kind
    :param device: where to put the model
    :raises FileNotFoundError: no such file
    :raises InterpreterFileError: corrupt file, wrong kind, or weights that do not fit the saved config
    """
    payload = read_payload(path)
    if kind is not None and payload["kind"] != Kind(kind):
        raise InterpreterFileError(f"{path}: holds a {payload['kind']} interpreter, but a {kind} one was asked for")
    try:
        config = InterpreterConfig.from_dict(payload["config"])
        vocabulary = Vocabulary.from_dict(payload["vocabulary"])
        tokenizer = HashingTokenizer.from_dict(payload["tokenizer"])
        model = ConstraintInterpreter(config, vocabulary)
        if (tokenizer.max_length, tokenizer.n_buckets) != (config.mission_length, config.n_buckets):
            raise ValueError("tokenizer settings differ from the model config")
    except SentenceModelError as err:
        raise InterpreterFileError(f"{path}: {err}") from err
    except (ValueError, TypeError, KeyError, RuntimeError) as err:
        raise InterpreterFileError(f"{path}: inconsistent interpreter file: {_first_line(err)}") from err
    try:
        model.load_state_dict(payload["state_dict"])
    except (TypeError, RuntimeError) as err:  # torch lists every key: the full text is kept as the cause
        raise InterpreterFileError(f"{path} does not match its config: {_mismatch(model, payload['state_dict'])}") from err
    model.info = dict(payload.get("info", {}))
    return model.to(device).eval()
