"""Kill and resume: a run SIGKILLed after a checkpoint, resumed with ``polco train --resume``, ends with the very
parameters of the uninterrupted run (sb3_polco/cli/checkpoints.py)."""

import json
import os
import subprocess
import sys

import pytest
import torch as th

from sb3_polco import PCPO
from sb3_polco.cli.main import main
from sb3_polco.cli.training import TrainSettings, resume, train

SETTINGS = dict(ground_truth=True, n_envs=2, timesteps=256, eval_episodes=2, text_source="synthetic",
                algo_kwargs={"n_steps": 16, "batch_size": 32}, checkpoint_every=3)

# Runs the same training in a subprocess and SIGKILLs it at the start of the 6th rollout (after the checkpoint of
# update 3, before the one of update 6).
KILLED = """
import os, signal, sys, torch
from stable_baselines3.common.callbacks import BaseCallback
from sb3_polco.cli.training import TrainSettings, train
torch.set_num_threads(1)

class Kill(BaseCallback):
    def _on_rollout_start(self):
        if self.model._n_updates == 5:
            os.kill(os.getpid(), signal.SIGKILL)
    def _on_step(self):
        return True

train(TrainSettings(**{settings}, out=sys.argv[1]), progress=False, callback=Kill())
"""


def _parameters(path):
    return PCPO.load(path, device="cpu").policy.state_dict()


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    # One thread, as the killed subprocess (a module fixture runs before the suite's one-thread fixture): the sums
    # of a matrix product depend on the thread count.
    threads = th.get_num_threads()
    th.set_num_threads(1)
    try:
        out = tmp_path_factory.mktemp("whole")
        summary = train(TrainSettings(**SETTINGS, out=str(out)), progress=False)
    finally:
        th.set_num_threads(threads)
    return out, summary


def test_a_finished_run_keeps_no_checkpoint(uninterrupted):
    out, summary = uninterrupted
    assert summary["timesteps"] == 256
    assert not (out / "checkpoint.zip").exists() and not (out / "checkpoint.json").exists()


def test_killed_and_resumed_ends_with_the_uninterrupted_model(uninterrupted, tmp_path):
    out = tmp_path / "run"
    script = KILLED.format(settings=repr(SETTINGS))
    result = subprocess.run([sys.executable, "-c", script, str(out)], capture_output=True, text=True,
                            env={**os.environ, "PYTHONPATH": os.getcwd(), "OMP_NUM_THREADS": "1"})
    assert result.returncode == -9, result.stderr  # SIGKILL
    assert not (out / "model.zip").exists()
    assert json.loads((out / "checkpoint.json").read_text())["num_timesteps"] == 3 * 32

    summary = resume(out, progress=False)
    assert summary["timesteps"] == 256
    expected = _parameters(uninterrupted[0] / "model.zip")
    resumed = _parameters(out / "model.zip")
    assert set(resumed) == set(expected)
    for name, tensor in expected.items():
        assert th.equal(resumed[name], tensor), name
    assert summary["overall"] == uninterrupted[1]["overall"]
    assert not (out / "checkpoint.zip").exists()


def test_resume_refuses_what_it_cannot_resume(uninterrupted, tmp_path, capsys):
    assert main(["train", "--resume", str(uninterrupted[0])]) == 2
    assert "the run finished" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path)]) == 2
    assert "no run.json" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path), "--seed", "3"]) == 2
    assert "give no other settings option (got --seed)" in capsys.readouterr().err


#: a run.json `--resume` accepts (the settings of a tiny ground-truth run)
RUN_JSON = json.dumps({**SETTINGS, "out": None})


@pytest.mark.parametrize("run_json, checkpoint_json, message", [
    ("[1, 2]", '{"num_timesteps": 96, "total_timesteps": 256}',
     "run.json holds a JSON list, not an object; it should hold the settings of the run"),
    ("not json", '{"num_timesteps": 96, "total_timesteps": 256}',
     "run.json is not JSON (Expecting value: line 1 column 1 (char 0)); it should hold the settings of the run"),
    ('{"seed": "three"}', '{"num_timesteps": 96, "total_timesteps": 256}', "run.json: seed='three'; expected an integer"),
    (RUN_JSON, "[96]", "checkpoint.json holds a JSON list, not an object"),
    (RUN_JSON, "{", "checkpoint.json is not JSON ("),
    (RUN_JSON, '{"num_timesteps": 96}', "checkpoint.json: total_timesteps=None; expected a positive integer"),
])
def test_resume_names_a_damaged_file(run_json, checkpoint_json, message, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    files = {"run.json": run_json.encode(), "checkpoint.json": checkpoint_json.encode(), "checkpoint.zip": b"PK"}
    for name, data in files.items():
        (out / name).write_bytes(data)
    assert main(["train", "--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"polco train: error: {out}") and message in err and len(err.splitlines()) == 1
    assert {path.name: path.read_bytes() for path in out.iterdir()} == files  # nothing written


def test_resume_names_overwrite_and_the_config(tmp_path, capsys):
    assert main(["train", "--resume", str(tmp_path), "--overwrite"]) == 2
    assert "continues the run in place; give no other settings option (got --overwrite)" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path), "--config", "pcpo.yml", "--checkpoint-every", "0"]) == 2
    assert "(got --checkpoint-every, --config)" in capsys.readouterr().err
