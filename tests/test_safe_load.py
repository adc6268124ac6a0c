"""Opening a model file runs no code from it (sb3_polco/algos/common/safe_load.py).

Each crafted file carries a payload that would create a marker file if it ran; the safe load must refuse it with a
message naming the entry, and the marker must not exist. The unsafe opt-in does run it (so the payloads are real).
"""

import base64
import contextlib
import json
import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_polco.algos import FPO, PCPO, TRPO
from sb3_polco.algos.common.safe_load import UnsafeModelError, decode_serialized_entries, restricted_loads
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv
from sb3_polco.envs.vec_env import HazardWorldVecEnv

SMALL = dict(n_steps=32, batch_size=32, seed=0, policy_kwargs=dict(net_arch=[8]))


class _WritesMarker:
    """Unpickling it calls ``exec``, which writes the marker file."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').write('ran')",)


def _small_model(tmp_path, algo=PCPO, **kwargs) -> Path:
    env = make_vec_env(RiskyBanditEnv, n_envs=2, seed=0)
    model = algo("MlpPolicy", env, **{**SMALL, **kwargs})
    model.learn(64)
    path = tmp_path / "model.zip"
    model.save(path)
    return path


def _replace_entry(path: Path, out: Path, key: str, payload: bytes) -> Path:
    """A copy of the zip ``path`` whose ``data`` entry ``key`` is the serialized ``payload``."""
    with zipfile.ZipFile(path) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    data[key] = {":type:": "<class 'object'>", ":serialized:": base64.b64encode(payload).decode()}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(out, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    return out


@pytest.mark.parametrize("key", ["policy_class", "observation_space", "lr_schedule"])
def test_a_crafted_zip_runs_nothing_and_says_why(tmp_path, key):
    marker = tmp_path / "marker"
    evil = _replace_entry(_small_model(tmp_path), tmp_path / "evil.zip", key, pickle.dumps(_WritesMarker(marker)))

    with pytest.raises(UnsafeModelError, match=rf"{key!r} refers to builtins.exec.*nothing from the file was run"):
        PCPO.load(evil)
    assert not marker.exists()

    # The legacy path does run it: the payload is real, and the opt-in is what lets it through.
    # exec returns None, which SB3 may fail to use as the entry: the code ran before that.
    with contextlib.suppress(Exception):
        PCPO.load(evil, unsafe_pickle=True)
    assert marker.read_text() == "ran"


def test_the_command_line_refuses_a_crafted_zip_in_one_line(tmp_path):
    marker = tmp_path / "marker"
    evil = _replace_entry(_small_model(tmp_path), tmp_path / "evil.zip", "policy_class",
                          pickle.dumps(_WritesMarker(marker)))
    result = subprocess.run([sys.executable, "-m", "sb3_polco", "evaluate", "--model", str(evil), "--episodes", "1"],
                            capture_output=True, text=True, env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "Traceback" not in result.stderr
    assert "refers to builtins.exec" in result.stderr and "--unsafe-pickle" in result.stderr
    assert not marker.exists()


def _lambda_schedule():
    return lambda progress: 1e-3 * progress


@pytest.mark.parametrize("payload,refusal", [
    (lambda: cloudpickle.dumps(_lambda_schedule()), "refers to cloudpickle"),  # a function by value: its code
    (lambda: pickle.dumps(getattr), "refers to builtins.getattr"),
    (lambda: pickle.dumps(os.system), "refers to posix.system|refers to nt.system"),
    (lambda: pickle.dumps(np.load), "refers to numpy.load"),  # an allowed package, but not a rebuilder
])
def test_globals_outside_the_allow_list_are_refused(payload, refusal):
    with pytest.raises(UnsafeModelError, match=refusal):
        restricted_loads(payload(), entry="x")


def test_a_referenced_class_is_not_called_nor_patched():
    from sb3_polco.policies.polco_policy import PolcoPolicy

    # GLOBAL PolcoPolicy, an empty tuple, REDUCE: a call of a class that may only be referenced.
    call = b"\x80\x04csb3_polco.policies.polco_policy\nPolcoPolicy\n)R."
    with pytest.raises(UnsafeModelError, match="would call PolcoPolicy"):
        restricted_loads(call, entry="policy_class")
    # GLOBAL PolcoPolicy, {"forward": None}, BUILD: would set a class attribute for the whole process.
    patch = b"\x80\x04csb3_polco.policies.polco_policy\nPolcoPolicy\n}\x8c\x07forward\x94N\x73b."
    with pytest.raises(UnsafeModelError, match="would set attributes of the class PolcoPolicy"):
        restricted_loads(patch, entry="policy_class")
    assert PolcoPolicy.forward is not None
    # Referencing it is what a saved model does.
    assert restricted_loads(pickle.dumps(PolcoPolicy)) is PolcoPolicy


@pytest.mark.parametrize("algo", [PCPO, TRPO, FPO])
def test_models_the_package_saves_decode_as_cloudpickle_does(tmp_path, algo):
    kwargs = {"policy_kwargs": dict(net_arch=[8], activation_fn=th.nn.ReLU, optimizer_class=th.optim.Adam)}
    path = _small_model(tmp_path, algo, **kwargs)
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    decoded = decode_serialized_entries(path)
    serialized = {key for key, item in data.items() if isinstance(item, dict) and ":serialized:" in item}
    assert set(decoded) == serialized and "policy_kwargs" in serialized  # a dict holding classes
    for key in serialized:
        expected = cloudpickle.loads(base64.b64decode(data[key][":serialized:"]))
        if key == "lr_schedule":
            assert decoded[key](0.5) == expected(0.5)
        elif isinstance(expected, np.ndarray):
            np.testing.assert_array_equal(decoded[key], expected)
        elif key not in ("_last_obs", "ep_info_buffer"):
            assert decoded[key] == expected, key


def test_a_polco_model_loads_safely_and_predicts_identically(tmp_path):
    env = HazardWorldVecEnv("budgetary", n_envs=2, seed=0)
    model = PCPO("PolcoPolicy", env, n_steps=16, batch_size=32, seed=0, policy_kwargs={"ground_truth": True})
    model.learn(32)
    model.save(tmp_path / "polco.zip")

    loaded = PCPO.load(tmp_path / "polco.zip", env=HazardWorldVecEnv("budgetary", n_envs=2, seed=0))
    obs = loaded.env.reset()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    for name, tensor in model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[name], tensor)


def test_a_damaged_weights_entry_is_one_clear_error(tmp_path):
    path = _small_model(tmp_path)
    with zipfile.ZipFile(path) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    entries["policy.pth"] = entries["policy.pth"][: len(entries["policy.pth"]) // 2]
    broken = tmp_path / "broken.zip"
    with zipfile.ZipFile(broken, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    with pytest.raises(ValueError, match=r"broken\.zip cannot be loaded as a PCPO model"):
        PCPO.load(broken)


def test_a_file_that_is_not_a_zip_is_one_clear_error(tmp_path):
    path = tmp_path / "interpreter.pt"
    path.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a model file"):
        PCPO.load(path)


@pytest.mark.parametrize("content", ["text", "torch"])
def test_a_zip_without_sb3s_data_entry_is_refused_naming_it(tmp_path, capsys, content):
    """A zip holding something else (or a torch.save file renamed .zip) is not a model: SB3's load would fail with
    a bare AssertionError ("No data found in the saved file")."""
    from sb3_polco.algos.common.safe_load import read_data_json
    from sb3_polco.cli.main import main

    bad = tmp_path / "bad.zip"
    if content == "text":
        with zipfile.ZipFile(bad, "w") as archive:
            archive.writestr("notes.txt", "hello")
    else:
        th.save({"weights": th.zeros(2)}, bad)
    for load in (read_data_json, PCPO.load, TRPO.load):
        with pytest.raises(ValueError, match=r"bad\.zip is not a model file \(a zip without the 'data' entry"):
            load(bad)
    assert main(["evaluate", "--model", str(bad), "--episodes", "1"]) == 2
    assert main(["render", "--model", str(bad), "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert [line.split(":")[0] for line in err] == ["polco evaluate", "polco render"]
    assert all("bad.zip is not a model file" in line for line in err)
    assert not (tmp_path / "x.gif").exists()
