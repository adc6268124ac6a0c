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
        raise InterpreterFileError(f"{path}: not a readable interpreter model file ({type(err).__name__}: {err})") from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InterpreterFileError(f"{path}: not a constraint interpreter file (no {FORMAT!r} format tag)")
    if payload.get("version") != VERSION:
        raise InterpreterFileError(f"{path}: interpreter file version {payload.get('version')!r}; this code reads {VERSION}")
    missing = [k for k in ("kind", "config", "vocabulary", "tokenizer", "state_dict") if k not in payload]
    if missing:
        raise InterpreterFileError(f"{path}: interpreter file lacks {', '.join(missing)}")
    return payload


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
        model.load_state_dict(payload["state_dict"])
    except SentenceModelError as err:
        raise InterpreterFileError(f"{path}: {err}") from err
    except (ValueError, TypeError, KeyError, RuntimeError) as err:
        raise InterpreterFileError(f"{path}: inconsistent interpreter file: {err}") from err
    model.info = dict(payload.get("info", {}))
    return model.to(device).eval()
