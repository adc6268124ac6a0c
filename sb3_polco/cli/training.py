"""The main job, ``polco train``: (pre-train the interpreter,) train with the batched VecEnv, evaluate.

Everything a run writes goes to one folder::

    OUT/interpreter.pt   the Stage-1 interpreter (when it was pre-trained here)
    OUT/model.zip        the trained model (interpreter inside; loads without the .pt)
    OUT/tb/              TensorBoard logs (rollout/ep_cost_mean, rollout/ep_cost_violation, train/pcpo_nu, ...)
    OUT/eval.json        J_R, Δ_C, Δ_RC on the test split, with the oracle ceiling
    OUT/run.json         the settings of the run (a continuation's also what it keeps from its model)

All arguments are checked and the model is built before anything is written, files are written atomically, and an
existing ``model.zip`` is never overwritten (pass ``overwrite=True`` to start over).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from sb3_polco.algos.defaults import ALGOS, algorithm_class, default_hyperparameters, out_of_range
from sb3_polco.cli.arguments import MAX_TRAIN_SEED
from sb3_polco.cli.checkpoints import ResumableCheckpoint, remove_checkpoint
from sb3_polco.constraints import check_compatible_kind
from sb3_polco.envs.registration import kind_of
from sb3_polco.interpreter.cache import PretrainedInterpreter
from sb3_polco.utils import atomic_write_bytes, check_output_dir, replace_atomically

POLICIES = ("PolcoPolicy", "CFPolicy")


@dataclass
class TrainSettings:
    """One training run.

    :param env: a registered Hazard World id
    :param algo: "pcpo", "trpo" or "fpo"
    :param policy: "PolcoPolicy" or "CFPolicy"
    :param timesteps: env steps of policy learning
    :param n_envs: parallel envs of the batched VecEnv
    :param seed: seed of everything (envs, torch, pre-training)
    :param data_dir: crowd-sourced texts (else ``POLCO_DATA_DIR``, else synthetic)
    :param text_source: "auto", "crowd" or "synthetic"
    :param interpreter: a pre-trained interpreter file; ``None`` pre-trains one (PolcoPolicy only)
    :param ground_truth: PolcoPolicy on the env's true M_C and h_C (Table 2(d))
    :param pretrain_trajectories: Stage-1 budget when pre-training here (paper: 5,000)
    :param pretrain_text_encoder: the interpreter's text encoder when pre-training here: "default", or "minilm"
        (the pre-trained sentence model; the ``lm`` extra)
    :param pretrain_members: 1 for one interpreter; K > 1 pre-trains a deep ensemble of K there (member k with seed
        ``seed + k``; Stage 1 takes K times as long; docs/INTERPRETER.md, "Ensembles")
    :param eval_episodes: test-split episodes of the final evaluation (paper: 5,000)
    :param algo_kwargs: algorithm hyperparameters (``n_steps``, ``target_kl``, ``gamma``, ...)
    :param policy_kwargs: extra policy arguments (ablation switches, sizes)
    :param env_kwargs: extra :class:`~sb3_polco.envs.HazardWorldVecEnv` arguments for the training and test envs
        (``n_walls``, ``gap_size`` for Lavawall, ...)
    :param out: the run folder
    :param trained_agent: a ``model.zip`` to continue training (as rl-zoo's ``--trained-agent``): its policy,
        interpreter and hyperparameters are kept, ``timesteps`` more steps are taken on top of the model's, and the
        envs are seeded from ``seed`` and the model's step count, so the new leg sees new episodes
    :param device: torch device of the model (``"cpu"``, ``"cuda"``, ``"auto"``)
    :param checkpoint_every: policy updates between the resumable checkpoints of ``OUT/checkpoint.zip`` (0: none;
        see :mod:`sb3_polco.cli.checkpoints`)
    """

    env: str = "HazardWorld-Budgetary-v0"
    algo: str = "pcpo"
    policy: str = "PolcoPolicy"
    timesteps: int = 1_000_000
    n_envs: int = 50
    seed: int = 0
    data_dir: str | None = None
    text_source: str = "auto"
    interpreter: str | None = None
    ground_truth: bool = False
    pretrain_trajectories: int = 5000
    pretrain_text_encoder: str = "default"
    pretrain_members: int = 1
    eval_episodes: int = 1000
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    out: str | None = None
    trained_agent: str | None = None
    device: str = "cpu"
    checkpoint_every: int = 25

    def _check_interpreter_file(self) -> None:
        from sb3_polco.interpreter.io import read_payload

        if not Path(self.interpreter).is_file():
            raise FileNotFoundError(f"interpreter file {self.interpreter!r} not found")
        check_compatible_kind(self.kind, read_payload(self.interpreter)["kind"], f"interpreter {self.interpreter!r}")

    @property
    def no_pretraining_reason(self) -> str:
        """Why the run pre-trains no interpreter ("" when it pre-trains one: PolcoPolicy with none given)."""
        if self.trained_agent is not None:
            return "a trained agent keeps its own interpreter"
        if self.policy != "PolcoPolicy":
            return f"{self.policy} has no interpreter"
        if self.ground_truth:
            return "ground_truth uses the env's M_C and h_C"
        if self.interpreter is not None:
            return f"the run uses the interpreter {str(self.interpreter)!r}"
        return ""

    def _check_pretraining(self) -> None:
        if self.pretrain_text_encoder not in PretrainedInterpreter.TEXT_ENCODERS:
            raise ValueError(f"pretrain_text_encoder={self.pretrain_text_encoder!r}; expected one of "
                             f"{', '.join(PretrainedInterpreter.TEXT_ENCODERS)}")
        # Stage-1 options of a run that pre-trains nothing would be ignored, yet recorded in run.json as if used.
        # (pretrain_trajectories is left alone: `polco reproduce` records every job's Stage-1 budget;
        # `polco train` refuses --pretrain-trajectories itself.)
        reason = self.no_pretraining_reason
        for name in ("pretrain_members", "pretrain_text_encoder"):
            if reason and getattr(self, name) != getattr(TrainSettings, name):
                raise ValueError(f"{name}={getattr(self, name)!r} applies only when the interpreter is pre-trained "
                                 f"here, and {reason}")

    def _check_algo_kwargs(self) -> None:
        if bad := out_of_range(self.algo, self.kind, self.algo_kwargs):
            name, value, expected = bad
            raise ValueError(f"algo_kwargs {name}={value!r}; expected {expected}")

    def _check_interpreter(self) -> None:
        if self.ground_truth and self.policy != "PolcoPolicy":
            raise ValueError("ground_truth applies to PolcoPolicy only")
        if self.ground_truth and self.interpreter:
            raise ValueError("ground_truth uses the env's M_C and h_C; do not also give an interpreter")
        if self.interpreter is not None and self.policy != "PolcoPolicy":
            raise ValueError(f"interpreter applies to PolcoPolicy only; {self.policy} (Constraint Fusion) encodes the "
                             "constraint text itself")
        if self.interpreter is not None:
            self._check_interpreter_file()

    def _check_ensemble_reading(self) -> None:
        from sb3_polco.interpreter.ensemble import READINGS

        reading = self.policy_kwargs.get("ensemble_reading", "mean")
        if reading not in READINGS:
            raise ValueError(f"policy_kwargs ensemble_reading={reading!r}; expected one of {', '.join(READINGS)}")
        if reading == "mean" or self.policy != "PolcoPolicy":
            return  # (a CFPolicy's PolcoPolicy-only argument is refused where the policy is built)
        if self.ground_truth:
            raise ValueError(f"policy_kwargs ensemble_reading={reading!r} combines an interpreter's members, and "
                             "ground_truth uses the env's M_C and h_C")
        if not self.no_pretraining_reason and self.pretrain_members == 1:
            raise ValueError(f"policy_kwargs ensemble_reading={reading!r} combines an ensemble's members; the "
                             "interpreter pre-trained here is one model (--pretrain-members K)")

    def check(self) -> None:
        """Raise ``ValueError`` naming the first bad setting (before anything runs or is written)."""
        self.kind = kind_of(self.env)
        if self.algo not in ALGOS:
            raise ValueError(f"algo={self.algo!r}; expected one of {', '.join(ALGOS)}")
        if self.policy not in POLICIES:
            raise ValueError(f"policy={self.policy!r}; expected one of {', '.join(POLICIES)}")
        for name in ("timesteps", "n_envs", "pretrain_trajectories", "pretrain_members", "eval_episodes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}={value!r}; expected a positive integer")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_TRAIN_SEED:
            raise ValueError(f"seed={self.seed!r}; expected an integer from 0 to {MAX_TRAIN_SEED} (the evaluation "
                             "plays seed 10,000 + seed)")
        check_device(self.device)
        if not isinstance(self.checkpoint_every, int) or self.checkpoint_every < 0:
            raise ValueError(f"checkpoint_every={self.checkpoint_every!r}; expected an integer >= 0 (0: no checkpoints)")
        self._check_interpreter()
        self._check_pretraining()
        for name in ("algo_kwargs", "policy_kwargs", "env_kwargs"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} must be a mapping, got {type(getattr(self, name)).__name__}")
        self._check_algo_kwargs()
        self._check_ensemble_reading()
        if self.trained_agent is not None:
            if not Path(self.trained_agent).is_file():
                raise FileNotFoundError(f"trained agent {self.trained_agent!r} not found")
            # The saved model already fixes these; silently ignoring them would mislead.
            for name in ("interpreter", "ground_truth", "algo_kwargs", "policy_kwargs"):
                if getattr(self, name):
                    raise ValueError(f"{name}={getattr(self, name)!r} cannot be combined with trained_agent: "
                                     "a trained agent keeps its own interpreter, inputs and hyperparameters")

    @property
    def run_name(self) -> str:
        policy = self.policy + ("-gt" if self.ground_truth else "")
        return f"{self.env.removesuffix('-v0')}-{self.algo}-{policy}-s{self.seed}"

    @property
    def out_dir(self) -> Path:
        return Path(self.out) if self.out else Path("runs") / self.run_name


def check_device(device: str) -> None:
    """Raise ``ValueError`` unless ``device`` is cpu, auto, or a CUDA device torch can use here."""
    if not isinstance(device, str) or not (device in ("cpu", "auto") or device.startswith("cuda")):
        raise ValueError(f"device={device!r}; expected cpu, cuda, cuda:N or auto")
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise ValueError(f"device={device!r}, but torch sees no CUDA GPU here")


def model_kind(model) -> str | None:
    """The constraint kind a model was trained for: its env's (kept as ``env_kind``), else its interpreter's;
    ``None`` when neither is known."""
    kind = getattr(model, "env_kind", None)
    interpreter = getattr(model.policy, "interpreter", None)
    return kind or getattr(interpreter, "kind", None)


def load_model(algo: str, path, kind: str | None = None, device: str = "cpu", unsafe_pickle: bool = False):
    """``algo``'s ``load`` of ``path`` (safe by default, see :mod:`sb3_polco.algos.common.safe_load`), refusing a
    model trained for constraints of another kind than ``kind`` (message names both)."""
    model = algorithm_class(algo).load(path, device=device, unsafe_pickle=unsafe_pickle)
    if kind is not None:
        check_compatible_kind(kind, model_kind(model), f"model {path}")
    return model


def provenance() -> dict[str, Any]:
    """What ran: the package versions, the CPU (name, family, model) and, for a git checkout, its commit (and
    whether it had local changes)."""
    import platform
    import subprocess
    from importlib.metadata import PackageNotFoundError, version

    versions = {"python": platform.python_version()}
    for name in ("sb3_polco", "torch", "stable_baselines3", "sb3_contrib", "gymnasium", "numpy"):
        try:
            versions[name] = version(name.replace("_", "-"))
        except PackageNotFoundError:
            versions[name] = None
    root = Path(__file__).resolve().parents[2]  # the checkout holding sb3_polco/
    commit, dirty = None, None
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip() or None
        dirty = bool(subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=10, check=True).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass  # not a checkout (an installed wheel), or no git
    from sb3_polco.runtime import cpu_description

    return {"versions": versions, "cpu": cpu_description(), "git_commit": commit, "git_dirty": dirty}


def _write_json(path: Path, data: dict) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=2, default=str) + "\n").encode())


def train(settings: TrainSettings, overwrite: bool = False, progress: bool = True, log=print,
          unsafe_pickle: bool = False, callback=None, update_log=None) -> dict:
    """Run one training job; returns the evaluation summary (also written to ``OUT/eval.json``).

    ``unsafe_pickle``: open ``settings.trained_agent`` with cloudpickle (runs code from the file; see
    :meth:`PCPO.load <sb3_polco.algos.common.cost_trpo.CostTRPO.load>`). ``callback``: an SB3 callback
    (or list) run beside the package's own during ``learn``. ``update_log``: a function that gets one line per
    policy update (steps, reward, cost, Δ_C, steps/s; :class:`~sb3_polco.algos.common.callbacks.UpdateLineCallback`)
    instead of the progress bar of ``learn``."""
    import torch

    from sb3_polco.envs.vec_env import HazardWorldVecEnv

    settings.check()
    out = check_output_dir(settings.out_dir, "run folder")
    model_path = out / "model.zip"
    if model_path.exists() and not overwrite:
        raise FileExistsError(f"{model_path} exists; pass --overwrite to train again")
    model, env_seed = None, settings.seed
    if settings.trained_agent is not None:
        model = _load_trained_agent(settings, unsafe_pickle)
        env_seed = continuation_seed(settings.seed, model.num_timesteps)
    # Building the env reads and checks the text files before anything is written.
    env = HazardWorldVecEnv(settings.kind, settings.n_envs, seed=env_seed, split="train",
                            data_dir=settings.data_dir, text_source=settings.text_source, **settings.env_kwargs)
    HazardWorldVecEnv(settings.kind, 1, split="test", data_dir=settings.data_dir, text_source=settings.text_source,
                      **settings.env_kwargs)
    _check_cached_interpreter(settings, overwrite)
    torch.manual_seed(settings.seed)
    # The model is built before anything is written: a setting that fails there (a net_arch of -1, a batch of one
    # step) then leaves a new folder unmade and an existing one as it was.
    if model is not None:
        model.set_env(env)
        model.set_random_seed(env_seed)
        model.tensorboard_log = str(out / "tb")
    elif settings.no_pretraining_reason:
        model = build_model(settings, env, out)
    else:
        _check_buildable(settings)  # before Stage 1, which takes minutes and writes OUT/interpreter.pt
        torch.manual_seed(settings.seed)  # Stage 1 starts from the generator it had before the stand-in was built
    out.mkdir(parents=True, exist_ok=True)
    record = {**asdict(settings), "provenance": provenance()}
    if settings.trained_agent is not None:
        # The continuation's settings leave these empty (the model fixes them); without them run.json would not say
        # which hyperparameters or policy arguments (an ensemble's reading, ablation switches) the run trained with.
        record["trained_agent_model"] = kept_from_model(model)
    _write_json(out / "run.json", record)
    timings: dict[str, float] = {}

    remove_checkpoint(out)  # a fresh run: a checkpoint left by an earlier one does not belong to it
    if model is None:
        model = build_model(settings, env, out, _pretrain(settings, out, progress, log, timings))
    return _learn_and_evaluate(settings, model, model.num_timesteps + settings.timesteps, progress, timings,
                               reset_num_timesteps=settings.trained_agent is None, callback=callback, log=update_log)


def resume(out: str | Path, progress: bool = True, log=print, callback=None, update_log=None) -> dict:
    """Continue the run in ``out`` from its last checkpoint (``polco train --resume OUT``), with the settings of its
    ``run.json``; on the same seed it ends with the model of an uninterrupted run (:mod:`sb3_polco.cli.checkpoints`)."""
    from sb3_polco.cli.checkpoints import CHECKPOINT_FILE, CHECKPOINT_INFO_FILE
    from sb3_polco.envs.vec_env import HazardWorldVecEnv

    out = Path(out)
    if not (out / "run.json").is_file():
        raise FileNotFoundError(f"{out} is not a run folder of `polco train` (no run.json)")
    if (out / "model.zip").exists():
        raise FileExistsError(f"{out / 'model.zip'} exists: the run finished; nothing to resume")
    if not (out / CHECKPOINT_FILE).is_file() or not (out / CHECKPOINT_INFO_FILE).is_file():
        raise FileNotFoundError(f"{out} has no checkpoint to resume from (one is written every checkpoint_every "
                                "updates); train it again instead")
    recorded = _read_json_object(out / "run.json", "the settings of the run")
    names = {f.name for f in fields(TrainSettings)}
    settings = TrainSettings(**{**{k: v for k, v in recorded.items() if k in names}, "out": str(out)})
    try:
        settings.check()
    except (ValueError, TypeError) as error:  # TypeError: a value of another type than any run.json holds
        raise ValueError(f"{out / 'run.json'}: {error}") from error
    info = _read_json_object(out / CHECKPOINT_INFO_FILE, "the checkpoint's step counts")
    total = info.get("total_timesteps")
    if isinstance(total, bool) or not isinstance(total, int) or total < 1:
        raise ValueError(f"{out / CHECKPOINT_INFO_FILE}: total_timesteps={total!r}; expected a positive integer "
                         "(the file is damaged: train the run again instead)")
    model = algorithm_class(settings.algo).load(out / CHECKPOINT_FILE, device=settings.device)
    env = HazardWorldVecEnv(settings.kind, settings.n_envs, seed=settings.seed, split="train",
                            data_dir=settings.data_dir, text_source=settings.text_source, **settings.env_kwargs)
    model.set_env(env)
    model.tensorboard_log = str(out / "tb")
    log(f"resuming {out} at {model.num_timesteps} of {total} env steps")
    return _learn_and_evaluate(settings, model, total, progress, {}, reset_num_timesteps=False,
                               callback=callback, log=update_log)


def _read_json_object(path: Path, holding: str) -> dict:
    """The JSON object of ``path`` (a file of a run folder, which holds ``holding``); ``ValueError`` naming the file
    when it is not JSON or not an object."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{path} is not JSON ({error}); it should hold {holding}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} holds a JSON {type(data).__name__}, not an object; it should hold {holding}")
    return data


def _learn_and_evaluate(settings: TrainSettings, model, total_timesteps: int, progress: bool, timings: dict,
                        reset_num_timesteps: bool, callback=None, log=None) -> dict:
    from sb3_polco.algos.common.callbacks import UpdateLineCallback
    from sb3_polco.algos.common.hparams import HyperparameterSummaryCallback
    from sb3_polco.evaluation import EVAL_N_ENVS, TEST_SEED_OFFSET, evaluate_vec, summarize
    from sb3_polco.plots.dashboard import write_dashboard_layout

    out = settings.out_dir
    # TensorBoard's CUSTOM SCALARS tab of OUT/tb shows reward, violations and the PCPO step from the start.
    write_dashboard_layout(out / "tb", "dashboard")
    callbacks = [HyperparameterSummaryCallback(settings=settings)]
    if log is not None:
        callbacks.append(UpdateLineCallback(log, total_timesteps))
    if settings.checkpoint_every:
        callbacks.append(ResumableCheckpoint(out, settings.seed, settings.checkpoint_every, total_timesteps))
    if callback is not None:
        callbacks.extend(callback if isinstance(callback, list) else [callback])
    start = time.perf_counter()
    model.learn(total_timesteps - model.num_timesteps, progress_bar=progress and log is None,
                tb_log_name=settings.run_name,
                reset_num_timesteps=reset_num_timesteps, callback=callbacks)
    timings["train_s"] = time.perf_counter() - start
    replace_atomically(out / "model.zip", model.save)
    remove_checkpoint(out)

    # What was evaluated, recorded so that `polco reproduce` can tell it is the evaluation a table asks for.
    evaluation = {"kind": settings.kind.value, "group_by": settings.kind.group_by, "episodes": settings.eval_episodes,
                  "seed": TEST_SEED_OFFSET + settings.seed, "split": "test", "n_envs": EVAL_N_ENVS,
                  "env_kwargs": settings.env_kwargs, "data_dir": settings.data_dir, "text_source": settings.text_source}
    start = time.perf_counter()
    results = evaluate_vec(model, evaluation["kind"], evaluation["episodes"], seed=evaluation["seed"],
                           n_envs=evaluation["n_envs"], split=evaluation["split"], data_dir=evaluation["data_dir"],
                           text_source=evaluation["text_source"], progress=progress, **evaluation["env_kwargs"])
    timings["eval_s"] = time.perf_counter() - start
    summary = summarize(results, group_by=evaluation["group_by"])
    summary.update({"settings": asdict(settings), "evaluation": evaluation, "timings": timings,
                    "timesteps": model.num_timesteps})
    _write_json(out / "eval.json", summary)
    return summary


def build_model(settings: TrainSettings, env, out: Path, interpreter: str | None = None):
    """The model ``polco train`` trains for ``settings`` on ``env`` (TensorBoard logs in ``out/tb``), with
    ``interpreter`` (default: ``settings.interpreter``) for a learned-input PolcoPolicy.

    :raises ValueError: the model cannot be built from these settings (the message says why)
    """
    policy_kwargs = dict(settings.policy_kwargs)
    if settings.policy == "PolcoPolicy":
        if settings.ground_truth:
            policy_kwargs["ground_truth"] = True
        else:
            policy_kwargs["interpreter"] = interpreter or settings.interpreter
    return _construct(settings, env, policy_kwargs, seed=settings.seed, tensorboard_log=str(out / "tb"),
                      device=settings.device)


def _check_buildable(settings: TrainSettings) -> None:
    """Build a stand-in for the model of a run that pre-trains its interpreter first: a ground-truth PolcoPolicy of
    the same hyperparameters and ``policy_kwargs``, on an env of its own, on the CPU and with no seed (the global
    generators of numpy and random are left alone), so that a setting that cannot build fails before Stage 1."""
    from sb3_polco.envs.vec_env import HazardWorldVecEnv

    env = HazardWorldVecEnv(settings.kind, settings.n_envs, split="train", data_dir=settings.data_dir,
                            text_source=settings.text_source, **settings.env_kwargs)
    # (the interpreter's own arguments are left out: the stand-in reads the env's M_C)
    policy_kwargs = {key: value for key, value in settings.policy_kwargs.items()
                     if key not in ("interpreter", "ensemble_reading")}
    _construct(settings, env, {**policy_kwargs, "ground_truth": True}, seed=None, device="cpu")


def _construct(settings: TrainSettings, env, policy_kwargs: dict, **kwargs):
    algo_kwargs = {**default_hyperparameters(settings.algo, settings.n_envs, settings.kind), **settings.algo_kwargs}
    try:
        return algorithm_class(settings.algo)(settings.policy, env, policy_kwargs=policy_kwargs, **kwargs,
                                              **algo_kwargs)
    except Exception as error:  # what the checks of the settings let through: SB3's assertions, torch's errors
        reason = " ".join(str(error).split()) or type(error).__name__
        raise ValueError(f"the {settings.algo} model cannot be built from these settings "
                         f"(policy_kwargs {settings.policy_kwargs}, algo_kwargs {settings.algo_kwargs}): "
                         f"{reason}") from error


def continuation_seed(seed: int, num_timesteps: int) -> int:
    """The env and torch seed of a run continuing a model at ``num_timesteps``: from both, so a continued leg
    neither replays the first leg's episodes nor depends on anything but the seed."""
    import numpy as np

    return int(np.random.SeedSequence([seed, num_timesteps]).generate_state(1)[0])


def kept_from_model(model) -> dict[str, Any]:
    """What a continuation keeps from its model instead of taking it from the settings: the algorithm's
    hyperparameters and the policy's arguments, as the TensorBoard text summary shows them (no weights)."""
    from sb3_polco.algos.common.hparams import algorithm_hyperparameters, policy_summary

    return {"algorithm": algorithm_hyperparameters(model), "policy": policy_summary(model)}


def _load_trained_agent(settings: TrainSettings, unsafe_pickle: bool = False):
    """The model to continue, checked against the settings (it must be the algorithm, policy and size asked for)."""
    from sb3_polco.algos.common.safe_load import UnsafeModelError

    path = settings.trained_agent
    try:
        model = algorithm_class(settings.algo).load(path, device=settings.device, unsafe_pickle=unsafe_pickle)
    except UnsafeModelError:
        raise
    except Exception as error:  # a zip that is not an SB3 model, or one of another algorithm
        raise ValueError(f"trained agent {path!r} cannot be loaded as a {settings.algo} model: {error}") from error
    check_compatible_kind(settings.kind, model_kind(model), f"trained agent {path!r}")
    policy = type(model.policy).__name__
    if policy != settings.policy:
        raise ValueError(f"trained agent {path!r} has policy {policy}; pass --policy {policy}")
    if model.n_envs != settings.n_envs:
        raise ValueError(f"trained agent {path!r} was trained with n_envs={model.n_envs}, not {settings.n_envs}: "
                         "its rollout buffer is sized for that many envs")
    if getattr(model.policy, "ground_truth", False):
        settings.ground_truth = True  # recorded in run.json; the model reads the env's true M_C and h_C
    return model


def _stage1_differences(path: Path, wanted, settings: TrainSettings) -> str:
    """How the interpreter file ``path`` differs from the Stage 1 this run would do: kind, trajectories, seed, text
    source, text encoder, members, the mask it learnt and every other field of the model config, its version
    included, so that a file made before a default changed is pre-trained again ("" when it matches)."""
    from sb3_polco.interpreter.io import payload_members, read_payload, recorded_text_source
    from sb3_polco.interpreter.stage1 import PretrainSettings
    from sb3_polco.text import make_text_source

    payload = read_payload(path)
    info = payload.get("info", {})
    recorded = PretrainSettings.recorded(info.get("settings", {}))
    source = type(make_text_source(settings.kind, "train", data_dir=settings.data_dir,
                                   source=settings.text_source)).__name__
    checks = [("kind", payload["kind"], wanted.kind), ("trajectories", recorded.get("trajectories"),
              wanted.trajectories), ("seed", recorded.get("seed"), wanted.seed),
              ("texts", recorded_text_source(info), source),
              ("text encoder", payload["config"].get("text_encoder", "default"), settings.pretrain_text_encoder),
              ("members", payload_members(payload), settings.pretrain_members),
              ("mask_self_triggers", recorded["mask_self_triggers"], wanted.mask_self_triggers)]
    recorded_config, wanted_config = payload["config"], wanted.resolved().config.to_dict()
    checks += [(f"config {name}", recorded_config.get(name), wanted_config[name]) for name in wanted_config
               if name not in ("kind", "text_encoder", "members")]
    return ", ".join(f"{name} {had} instead of {want}" for name, had, want in checks if had != want)


def _stage1_settings(settings: TrainSettings):
    from sb3_polco.interpreter.model import stage1_config
    from sb3_polco.interpreter.stage1 import PretrainSettings

    # The interpreter learns the M_C the training env shows (its mask_self_triggers option).
    return PretrainSettings(kind=settings.kind, trajectories=settings.pretrain_trajectories, seed=settings.seed,
                            config=stage1_config(settings.kind, settings.pretrain_text_encoder),
                            mask_self_triggers=settings.env_kwargs.get("mask_self_triggers", False))


def _check_cached_interpreter(settings: TrainSettings, overwrite: bool) -> None:
    """Refuse to replace a run folder's ``interpreter.pt`` of other Stage-1 settings without ``overwrite``."""
    path = settings.out_dir / "interpreter.pt"
    if settings.no_pretraining_reason:
        return
    if path.exists() and not overwrite:
        differences = _stage1_differences(path, _stage1_settings(settings), settings)
        if differences:
            raise FileExistsError(f"{path} was pre-trained with other settings ({differences}); pass --overwrite to "
                                  "pre-train it again, or --interpreter FILE")


def _pretrain(settings: TrainSettings, out: Path, progress: bool, log, timings: dict) -> str:
    from sb3_polco.interpreter.io import save_interpreter
    from sb3_polco.interpreter.stage1 import pretrain_members

    path = out / "interpreter.pt"
    wanted = _stage1_settings(settings)
    if path.exists():
        differences = _stage1_differences(path, wanted, settings)
        if not differences:
            log(f"using the interpreter pre-trained earlier in this run folder: {path}")
            return str(path)
        log(f"pre-training again: {path} was pre-trained with other settings ({differences})")
    start = time.perf_counter()
    model, report = pretrain_members(wanted, settings.pretrain_members, data_dir=settings.data_dir,
                                     text_source=settings.text_source, progress=progress, log=log)
    timings["pretrain_s"] = time.perf_counter() - start
    save_interpreter(model, path, info=report)
    val = report.get("validation", {})
    if val:
        log(f"Stage 1 done in {timings['pretrain_s']:.0f} s: validation (held-out texts, {val.get('n_maps', '?')} maps) "
            f"cell accuracy {val['acc']:.4f}, ROC AUC {val['auc']:.4f}, MSE(ĥ_C) {val['mse']:.3f}")
    return str(path)
