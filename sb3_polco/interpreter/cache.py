"""Pre-trained interpreters made on first use and cached: what ``PCPO("PolcoPolicy", env)`` uses when no
interpreter is given, and what the zoo placeholder ``pretrained:<kind>[:<trajectories>][:<text encoder>][:members=<K>]``
resolves to.

Stage 1 runs once per kind, budget and set of training texts (a few minutes on 2 cores at the default 5,000
trajectories, with a progress bar), and the file is kept in :func:`cache_dir`; later runs load it.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sb3_polco.constraints import KINDS, Kind

#: Stage-1 budget when none is given (paper: 5,000 random trajectories)
DEFAULT_TRAJECTORIES = 5000


@dataclass(frozen=True)
class PretrainedInterpreter:
    """The placeholder ``pretrained:<kind>[:<trajectories>][:<text encoder>][:members=<K>]`` for
    ``policy_kwargs.interpreter``.

    :param kind: constraint kind of the interpreter (must be the env's)
    :param trajectories: Stage-1 random-policy trajectories (``None``: the launcher's default, paper 5,000)
    :param text_encoder: "default", or "minilm" for the pre-trained sentence model (the ``lm`` extra)
    :param members: 1 for one model; K > 1 for a deep ensemble of K, each pre-trained with its own seed
        (docs/INTERPRETER.md, "Ensembles"; Stage 1 takes K times as long)
    """

    kind: str
    trajectories: int | None = None
    text_encoder: str = "default"
    members: int = 1

    PREFIX = "pretrained"
    MEMBERS = "members="
    TEXT_ENCODERS = ("default", "minilm")  # sb3_polco.interpreter.text_encoder's, without importing torch
    FORM = ("pretrained:<kind>[:<trajectories>][:<text encoder>][:members=<K>], with <kind> one of " + ", ".join(KINDS)
            + " and <text encoder> one of " + ", ".join(TEXT_ENCODERS))

    @classmethod
    def parse(cls, text: str) -> PretrainedInterpreter | None:
        """The placeholder ``text`` stands for, ``None`` when it is not one (a file path); ``ValueError`` if malformed.

        :param text: the value of ``policy_kwargs.interpreter``
        """
        head, *rest = text.split(":")
        if head != cls.PREFIX:
            return None
        if not 1 <= len(rest) <= 4 or rest[0] not in KINDS:
            raise ValueError(f"expected {cls.FORM}")
        kind, *options = rest
        members = 1
        if options and options[-1].startswith(cls.MEMBERS):
            count = options.pop()[len(cls.MEMBERS):]
            if not count.isdecimal() or int(count) < 1:
                raise ValueError(f"expected {cls.FORM}, with <K> a positive integer")
            members = int(count)
        if any(option.lower().startswith(cls.MEMBERS) for option in options):
            raise ValueError(f"expected {cls.FORM}: members=<K> comes last, once")
        text_encoder = "default"
        if options and options[-1] in cls.TEXT_ENCODERS:
            text_encoder = options.pop()
        trajectories = None
        if options:
            if len(options) > 1 or not options[0].isdecimal() or int(options[0]) < 2:
                raise ValueError(f"expected {cls.FORM}, with <trajectories> an integer >= 2")
            trajectories = int(options[0])
        return cls(kind, trajectories, text_encoder, members)

    def __str__(self) -> str:
        return ":".join([self.PREFIX, self.kind, *([str(self.trajectories)] if self.trajectories else []),
                         *([self.text_encoder] if self.text_encoder != "default" else []),
                         *([f"{self.MEMBERS}{self.members}"] if self.members != 1 else [])])


def cache_dir() -> Path:
    """Where pre-trained interpreters are kept: ``$POLCO_CACHE_DIR``, else ``$XDG_CACHE_HOME/sb3_polco``,
    else ``~/.cache/sb3_polco``."""
    if os.environ.get("POLCO_CACHE_DIR"):
        return Path(os.environ["POLCO_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "sb3_polco"


def _cache_digest(source, text_encoder: str = "default", members: int = 1, mask_self_triggers: bool = False) -> str:
    """A digest of every text a source serves and of the model to train: the cache key of the interpreter trained on
    them (a new default model, e.g. the relational seen map, never loads a file made for an older one)."""
    from sb3_polco.interpreter.model import default_config

    texts = {key: source.texts(key) for key in source.keys}
    config = default_config(source.kind, text_encoder).to_dict()
    if text_encoder == "default":  # files cached before the text encoder was a setting keep their name
        del config["text_encoder"], config["text_model"]
    config["members"] = members
    if mask_self_triggers:  # the other labels; files of the current-state mask keep their name
        config["mask_self_triggers"] = True
    data = json.dumps({"source": type(source).__name__, "kind": str(source.kind), "texts": texts, "config": config},
                      sort_keys=True)
    return hashlib.sha256(data.encode()).hexdigest()[:12]


def pretrained_interpreter(
    kind: str,
    trajectories: int = DEFAULT_TRAJECTORIES,
    data_dir: str | None = None,
    text_source: str = "auto",
    progress: bool = True,
    log: Callable[[str], None] | None = print,
    text_encoder: str = "default",
    members: int = 1,
    mask_self_triggers: bool = False,
) -> Path:
    """A Stage-1 interpreter file for ``kind``, pre-trained (seed 0; an ensemble's members seeds 0 .. K - 1) on the
    train-split texts the env will use, the first time it is asked for, and cached in
    ``cache_dir()/interpreters/<kind>-n<trajectories>-s0[-<text encoder>][-m<K>][-st]-<digest>.pt``.

    The training texts and the kind's default model are part of the name (a digest of them), so crowd-sourced and
    synthetic texts, another data folder, or a model of another version, never share a file. Every seed of a
    method uses the same interpreter, as in the paper.

    :param kind: constraint kind
    :param trajectories: random-policy trajectories of Stage 1
    :param data_dir: the crowd-sourced texts (else ``$POLCO_DATA_DIR``, else the synthetic ones)
    :param text_source: "auto", "crowd" or "synthetic"
    :param progress: show Stage 1's progress bar
    :param log: where to say what happens (``None``: nowhere)
    :param text_encoder: "default", or "minilm" (the pre-trained sentence model; the ``lm`` extra)
    :param members: 1 for one model, K > 1 for a deep ensemble of K
    :param mask_self_triggers: learn the M_C of the env option ``mask_self_triggers`` (:class:`.PretrainSettings`)
    """
    from sb3_polco.interpreter.io import save_interpreter
    from sb3_polco.interpreter.model import stage1_config
    from sb3_polco.interpreter.stage1 import PretrainSettings, pretrain_members
    from sb3_polco.text import make_text_source

    log = log or (lambda *_: None)
    source = make_text_source(kind, "train", data_dir=data_dir, source=text_source)
    encoder = "" if text_encoder == "default" else f"-{text_encoder}"
    ensemble = "" if members == 1 else f"-m{members}"
    mask = "-st" if mask_self_triggers else ""
    digest = _cache_digest(source, text_encoder, members, mask_self_triggers)
    path = cache_dir() / "interpreters" / f"{kind}-n{trajectories}-s0{encoder}{ensemble}{mask}-{digest}.pt"
    if path.is_file():
        log(f"using the cached pre-trained interpreter {path}")
        return path
    what = f"the {kind} interpreter" if members == 1 else f"a {members}-member {kind} ensemble"
    log(f"pre-training {what} on {trajectories} random trajectories (once; cached as {path})")
    settings = PretrainSettings(kind=kind, trajectories=trajectories, seed=0,
                                config=stage1_config(kind, text_encoder), mask_self_triggers=mask_self_triggers)
    model, report = pretrain_members(settings, members, source=source, progress=progress, log=log)
    save_interpreter(model, path, info=report)
    return path


def default_interpreter_for(source, trajectories: int = DEFAULT_TRAJECTORIES, progress: bool = True,
                            log: Callable[[str], None] = print, text_encoder: str = "default", members: int = 1,
                            mask_self_triggers: bool = False):
    """The cached pre-trained interpreter (loaded) for the texts of an env's text ``source``: trained on the
    train split of the same texts (a Lavawall env reads Budgetary texts, so a Budgetary interpreter), on the M_C the
    env shows (``mask_self_triggers``)."""
    from sb3_polco.interpreter.io import load_interpreter
    from sb3_polco.text import CrowdTextSource

    kind = Kind(source.kind).texts
    crowd = isinstance(source, CrowdTextSource)
    path = pretrained_interpreter(kind, trajectories, data_dir=str(source.path.parent) if crowd else None,
                                  text_source="crowd" if crowd else "synthetic", progress=progress, log=log,
                                  text_encoder=text_encoder, members=members, mask_self_triggers=mask_self_triggers)
    return load_interpreter(path, kind=kind)
