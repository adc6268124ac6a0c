"""A table × seeds, expanded into the runs that make it: Stage-1 pre-trainings, then jobs.

Every path in a job is relative to the results root ``OUT`` (the runs execute with ``OUT`` as their working
directory), so the files a run writes are the same wherever it ran: in a local process or on a Ray node.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sb3_polco.cli.arguments import MAX_TRAIN_SEED
from sb3_polco.evaluation import TEST_SEED_OFFSET
from sb3_polco.reproduce.tables import Method, Table

INTERPRETERS = "interpreters"
TEXT_SOURCES = ("auto", "crowd", "synthetic")


def interpreter_path(kind: str) -> str:
    """Where Stage 1 keeps the interpreter of ``kind``, relative to ``OUT``."""
    return f"{INTERPRETERS}/{kind}.pt"


#: the largest training seed, ``polco train``'s: its evaluation seed, ``TEST_SEED_OFFSET`` above it, stays below
#: 2**31, so ``polco evaluate --seed`` can replay the run and every generator (numpy's legacy one: below 2**32) takes both
MAX_SEED = MAX_TRAIN_SEED


def seed_range_error(seed: int) -> str | None:
    """Why ``seed`` (an int) is no training seed of a run, else ``None``."""
    if not 0 <= seed <= MAX_SEED:
        return (f"seeds must be from 0 to {MAX_SEED:,} (the evaluation seed is {TEST_SEED_OFFSET:,} + seed, below "
                f"2**31), got {seed}")
    return None


def check_seeds(seeds) -> list[int]:
    """``seeds`` as a list of distinct integers from 0 to :data:`MAX_SEED`; ``ValueError`` naming a bad one."""
    if isinstance(seeds, (str, int)) or not isinstance(seeds, Sequence) or not seeds:
        raise ValueError(f"seeds={seeds!r}; expected a non-empty list of integers, e.g. --seeds 0 1 2")
    out = []
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed {seed!r}; expected a non-negative integer, e.g. --seeds 0 1 2")
        if (error := seed_range_error(seed)) is not None:
            raise ValueError(error)
        if seed in out:
            raise ValueError(f"seed {seed} is given twice")
        out.append(seed)
    return out


@dataclass
class Options:
    """What every run of an invocation shares.

    :param seeds: training seeds (and evaluation episode seeds ``10_000 + seed``)
    :param timesteps: env steps of policy learning per run (``None``: the table's default)
    :param n_envs: parallel envs of the batched training VecEnv
    :param eval_episodes: test-split episodes per run (interpreter tables: constraint-map pairs per kind)
    :param data_dir: crowd-sourced texts (else ``POLCO_DATA_DIR``, else synthetic)
    :param text_source: "auto", "crowd" or "synthetic"
    :param methods: slugs of the rows to run (``None``: all)
    :param algo_kwargs: algorithm hyperparameters for every trained row (``n_steps``, ...)
    :param pretrain_trajectories: Stage-1 random trajectories per kind (paper: 5,000)
    :param pretrain_epochs: Stage-1 epochs (``None``: the kind's default)
    :param pretrain_rollout_length: Stage-1 trajectory length (paper: 200)
    :param pretrain_text_encoder: the interpreters' text encoder: "default" (an embedding learnt on the train
        texts) or "minilm" (the frozen pre-trained sentence model of the ``lm`` extra)
    :param pretrain_members: models per interpreter; more than one is a deep ensemble of models pre-trained with
        seeds 0, 1, ... (:func:`~sb3_polco.interpreter.stage1.pretrain_members`)
    """

    seeds: Sequence[int] = (0, 1, 2)
    timesteps: int | None = None
    n_envs: int = 50
    eval_episodes: int = 5000
    data_dir: str | None = None
    text_source: str = "auto"
    methods: Sequence[str] | None = None
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    pretrain_trajectories: int = 5000
    pretrain_epochs: int | None = None
    pretrain_rollout_length: int = 200
    pretrain_text_encoder: str = "default"
    pretrain_members: int = 1

    def check(self, table: Table) -> None:
        """Raise ``ValueError`` naming the first bad option; resolves ``data_dir`` to an absolute path."""
        self.seeds = check_seeds(self.seeds)
        for name in ("timesteps", "n_envs", "eval_episodes", "pretrain_trajectories", "pretrain_epochs",
                     "pretrain_rollout_length", "pretrain_members"):
            value = getattr(self, name)
            optional = name in ("timesteps", "pretrain_epochs")
            if not (optional and value is None) and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ValueError(f"{name}={value!r}; expected a positive integer")
        if self.pretrain_trajectories < 2:
            raise ValueError(f"pretrain_trajectories={self.pretrain_trajectories}; Stage 1 needs at least 2")
        from sb3_polco.interpreter.text_encoder import TEXT_ENCODERS

        if self.pretrain_text_encoder not in TEXT_ENCODERS:
            raise ValueError(f"pretrain_text_encoder={self.pretrain_text_encoder!r}; expected one of "
                             f"{', '.join(TEXT_ENCODERS)}")
        if self.pretrain_text_encoder == "minilm":
            from sb3_polco.interpreter.sentence_model import reference

            reference()  # the lm extra is installed: said now, not after the first Stage 1 fails
        if self.text_source not in TEXT_SOURCES:
            raise ValueError(f"text_source={self.text_source!r}; expected one of {', '.join(TEXT_SOURCES)}")
        if not isinstance(self.algo_kwargs, dict):
            raise ValueError(f"algo_kwargs must be a mapping, got {type(self.algo_kwargs).__name__}")
        if self.methods is not None:
            if isinstance(self.methods, str) or not self.methods:
                raise ValueError(f"methods={self.methods!r}; expected a non-empty list of slugs of {table.name}: "
                                 f"{', '.join(table.slugs)}")
            for slug in self.methods:
                table.method(slug)
        # Runs execute inside OUT and record their settings: the data folder must be an absolute path, and is
        # resolved once here so every run records the same texts (the environment variable included).
        data_dir = self.data_dir or os.environ.get("POLCO_DATA_DIR") or None
        if data_dir is not None and self.text_source != "synthetic":
            if not Path(data_dir).is_dir():
                raise FileNotFoundError(f"data folder {data_dir!r} not found (give --data-dir or POLCO_DATA_DIR)")
            self.data_dir = str(Path(data_dir).resolve())
        else:
            self.data_dir = None


@dataclass
class Pretraining:
    """Stage 1 of one kind: the interpreter every run of that kind uses.

    :param kind: constraint kind
    :param settings: :class:`~sb3_polco.interpreter.stage1.PretrainSettings` arguments
    :param data_dir: crowd-sourced texts
    :param text_source: "auto", "crowd" or "synthetic"
    :param members: models in the interpreter (more than one: a deep ensemble; member ``k`` is pre-trained with
        seed ``k``)
    :param threads: torch threads of the pre-training (not part of the settings a cached file is checked
        against: it changes the numerics, not what is learned)
    """

    kind: str
    settings: dict[str, Any]
    data_dir: str | None
    text_source: str
    members: int = 1
    threads: int = 1

    @property
    def path(self) -> str:
        return interpreter_path(self.kind)

    @property
    def label(self) -> str:
        ensemble = f", {self.members}-member ensemble" if self.members > 1 else ""
        return f"Stage 1 ({self.kind} interpreter{ensemble})"


@dataclass
class Job:
    """One run of a table: a method and a seed, in the folder ``OUT/<table>/<slug>-s<seed>``.

    :param table: table name
    :param method: the row
    :param seed: the seed
    :param kind: constraint kind of the interpreter it uses (the training kind)
    :param settings: what it runs with (``TrainSettings`` arguments for a trained row), recorded in its
        ``eval.json`` and compared there when it is read back
    :param evaluation: the evaluation of a trained model the table reads where ``train()``'s may not give it
        (``kind``, ``group_by``, ``episodes``, ``seed``, ``env_kwargs``, texts), else ``None``; :mod:`.execute`
        copies it from ``eval.json`` when that is the same evaluation
    """

    table: str
    method: Method
    seed: int
    kind: str
    settings: dict[str, Any]
    evaluation: dict[str, Any] | None = None

    @property
    def name(self) -> str:
        return f"{self.method.slug}-s{self.seed}"

    @property
    def folder(self) -> str:
        return f"{self.table}/{self.name}"

    @property
    def label(self) -> str:
        return self.folder

    @property
    def evaluation_file(self) -> str | None:
        """The file of the runner's own evaluation, in the job folder (``None`` when there is none)."""
        if self.evaluation is None:
            return None
        return f"eval-{self.evaluation['kind']}-by_{self.evaluation['group_by']}.json"

    @property
    def interpreters(self) -> list[str]:
        """The Stage-1 files the job reads (relative to ``OUT``)."""
        if not self.method.needs_interpreter:
            return []
        kinds = self.settings["kinds"] if self.method.job_type == "interpreter" else [self.kind]
        return [interpreter_path(kind) for kind in kinds]


def _plain(value):
    """``value`` as JSON reads it back (tuples become lists), so recorded and requested settings compare."""
    return json.loads(json.dumps(value))


def expand(table: Table, options: Options) -> tuple[list[Pretraining], list[Job]]:
    """The Stage-1 pre-trainings and the jobs of ``table`` under ``options`` (checked first).

    Jobs are ordered seed by seed, so that an interrupted invocation has every method of the first seeds.
    """
    options.check(table)
    methods = [m for m in table.methods if options.methods is None or m.slug in options.methods]
    jobs = [_job(table, method, seed, options) for seed in options.seeds for method in methods]
    kinds = sorted({job.kind for job in jobs if job.method.needs_interpreter})
    if table.kinds and any(m.needs_interpreter for m in methods):
        kinds = list(table.kinds)
    pretrainings = [
        Pretraining(kind, {"kind": kind, "trajectories": options.pretrain_trajectories,
                           "epochs": options.pretrain_epochs, "rollout_length": options.pretrain_rollout_length,
                           "seed": 0, "config": _interpreter_config(kind, options.pretrain_text_encoder)},
                    options.data_dir, options.text_source, options.pretrain_members)
        for kind in kinds
    ]
    return pretrainings, jobs


def _interpreter_config(kind: str, text_encoder: str) -> dict | None:
    """:func:`~sb3_polco.interpreter.model.stage1_config` as ``PretrainSettings.to_dict`` writes it (plain data,
    for the job's settings)."""
    from sb3_polco.interpreter.model import stage1_config

    config = stage1_config(kind, text_encoder)
    return None if config is None else config.to_dict()


def _job(table: Table, method: Method, seed: int, options: Options) -> Job:
    from sb3_polco.envs.registration import kind_of

    texts = {"data_dir": options.data_dir, "text_source": options.text_source}
    eval_seed = TEST_SEED_OFFSET + seed  # train()'s test episodes: every method of a seed plays the same ones
    if method.job_type == "interpreter":
        settings = {"model": interpreter_path("KIND") if method.interpreter == "pretrained" else "rule",
                    "kinds": list(table.kinds), "maps": options.eval_episodes, "rollout_length": 200,
                    "seed": eval_seed, "split": "test", **texts}
        return Job(table.name, method, seed, table.kinds[0], _plain(settings))

    train_kind = kind_of(table.env)
    eval_kind = table.eval_kind or train_kind
    eval_env_kwargs = table.eval_env_kwargs if table.eval_kind else table.env_kwargs
    evaluation = {"kind": eval_kind, "group_by": table.group_by, "episodes": options.eval_episodes,
                  "seed": eval_seed, "split": "test", "env_kwargs": dict(eval_env_kwargs), **texts}
    if method.job_type == "evaluate":
        return Job(table.name, method, seed, train_kind, _plain({"agent": method.agent, **evaluation}))

    settings = {
        "env": table.env, "algo": method.algo, "policy": method.policy,
        "timesteps": options.timesteps or table.timesteps, "n_envs": options.n_envs, "seed": seed,
        **texts, "interpreter": interpreter_path(train_kind) if method.needs_interpreter else None,
        "ground_truth": method.ground_truth, "pretrain_trajectories": options.pretrain_trajectories,
        "eval_episodes": options.eval_episodes, "algo_kwargs": dict(options.algo_kwargs),
        "policy_kwargs": dict(method.policy_kwargs), "env_kwargs": dict(table.env_kwargs),
        "out": f"{table.name}/{method.slug}-s{seed}",
    }
    # train()'s own evaluation (its env's test split) serves tables grouped by h_C as it is. Run folders written
    # before train() grouped by the kind's field hold h_C groups alone, so per-d and per-key tables name their own
    # file, which execute copies from a new eval.json and evaluates anew for an old one.
    own = eval_kind == train_kind and table.group_by == "cost_limit" and eval_env_kwargs == table.env_kwargs
    return Job(table.name, method, seed, train_kind, _plain(settings), None if own else _plain(evaluation))
