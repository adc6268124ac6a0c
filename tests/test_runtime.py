"""The project's torch set-up: OpenMP wait policy, thread counts, device checks."""

import os
import platform
import subprocess
import sys

import pytest
import torch

from sb3_polco import runtime
from sb3_polco.cli.training import TrainSettings

PRINT_POLICY = "import os, sb3_polco; print(os.environ.get('OMP_WAIT_POLICY'))"


def _python(code: str, **env: str) -> str:
    environ = {key: value for key, value in os.environ.items() if key != "OMP_WAIT_POLICY"}
    return subprocess.run([sys.executable, "-c", code], env={**environ, **env}, capture_output=True, text=True,
                          check=True).stdout.strip()


def test_importing_sb3_polco_makes_openmp_wait_passively_unless_told_otherwise():
    assert _python(PRINT_POLICY) == "PASSIVE"
    assert _python(PRINT_POLICY, OMP_WAIT_POLICY="ACTIVE") == "ACTIVE"
    # Too late once torch runs: the policy is left alone, and prepare_openmp says it does not apply.
    assert _python("import torch, os; from sb3_polco.runtime import prepare_openmp; "
                   "print(prepare_openmp(), os.environ.get('OMP_WAIT_POLICY'))") == "False None"


def test_cpu_description_names_the_first_processor_with_its_family_and_model():
    cpuinfo = ("processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 26\nmodel\t\t: 2\nmodel name\t: AMD EPYC\n\n"
               "processor\t: 1\ncpu family\t: 25\nmodel\t\t: 1\nmodel name\t: another CPU\n")
    assert runtime.cpu_description(cpuinfo) == "AMD EPYC (family 26, model 2)"
    # No /proc/cpuinfo (not Linux): what platform says, never an empty string.
    assert runtime.cpu_description("") == (platform.processor() or platform.machine())
    assert runtime.cpu_description()


def test_default_threads_split_the_cores_between_runs_and_update_threads(monkeypatch):
    monkeypatch.setattr(runtime, "available_cores", lambda: 2)
    assert runtime.default_threads() == 1
    assert runtime.default_threads(workers=2) == 1
    monkeypatch.setattr(runtime, "available_cores", lambda: 16)
    assert runtime.default_threads() == 8
    assert runtime.default_threads(workers=2) == 4


def test_configure_torch_takes_the_argument_then_omp_num_threads(monkeypatch):
    before = torch.get_num_threads()
    try:
        monkeypatch.setenv("OMP_NUM_THREADS", "3")
        assert runtime.configure_torch() == 3 == torch.get_num_threads()
        assert runtime.configure_torch(threads=1) == 1 == torch.get_num_threads()
        monkeypatch.delenv("OMP_NUM_THREADS")
        monkeypatch.setattr(runtime, "available_cores", lambda: 4)
        assert runtime.configure_torch() == 2
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("device", ["gpu", "cuda0", ""])
def test_bad_device_names_are_refused(device):
    with pytest.raises(ValueError, match="device="):
        TrainSettings(device=device).check()


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message on a machine without a GPU")
def test_cuda_without_a_gpu_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(ValueError, match="no CUDA GPU"):
        TrainSettings(device="cuda", out=str(tmp_path / "run")).check()
    assert not (tmp_path / "run").exists()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_training_on_cuda_runs_end_to_end(tmp_path):
    from sb3_polco.cli.training import train

    summary = train(TrainSettings(ground_truth=True, timesteps=2_000, n_envs=4, eval_episodes=8, device="cuda",
                                  out=str(tmp_path / "run")), progress=False)
    assert summary["timesteps"] >= 2_000


def test_the_command_line_starts_without_torch():
    """`polco --help` must not load torch (seconds): the packages import their heavy names on first use."""
    code = "import sys, sb3_polco, sb3_polco.cli.main; sb3_polco.cli.main.build_parser(); assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ, "PYTHONPATH": os.getcwd()})


def test_polco_policies_resolve_whatever_was_imported_first():
    code = ("from sb3_polco.algos import PCPO; from sb3_polco.envs.vec_env import HazardWorldVecEnv; "
            "env = HazardWorldVecEnv('budgetary', 2, text_source='synthetic'); "
            "m = PCPO('CFPolicy', env, n_steps=8, batch_size=16); assert type(m.policy).__name__ == "
            "'ConstraintFusionPolicy'; assert 'PolcoPolicy' in PCPO.policy_aliases")
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ, "PYTHONPATH": os.getcwd()})
