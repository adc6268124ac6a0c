import contextlib
from pathlib import Path

import pytest
import torch

#: The crowd-sourced texts, beside the checkout as CI lays them out (../shared/hazardworld).
DATA_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "hazardworld"


@pytest.fixture
def data_dir() -> Path:
    if not (DATA_DIR / "budgetary-train.json").exists():
        pytest.skip(f"crowd-sourced data not found at {DATA_DIR}")
    return DATA_DIR


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_kept_by_pytest(tmp_path_factory):
    """SB3 gives every ``learn()`` without a log folder a new ``$TMPDIR/SB3-<time>`` folder (``SB3_LOGDIR`` else);
    the suite's hundreds of them go into pytest's own temporary folder, which pytest prunes."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))
        yield


@pytest.fixture(autouse=True)
def _no_data_dir_from_shell(monkeypatch):
    """Tests say which texts they use; a POLCO_DATA_DIR in the shell must not change them."""
    monkeypatch.delenv("POLCO_DATA_DIR", raising=False)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tiny networks: torch's intra-op threads only add contention on a 2-core machine running pytest -n 2."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@contextlib.contextmanager
def gym_patches_undone():
    """Importing rl_zoo3 swaps gymnasium's TimeLimit (and adds ``np.bool8``) for the whole process
    (``rl_zoo3.gym_patches``); put gymnasium's own back afterwards."""
    import gymnasium
    import numpy as np
    from gymnasium.envs import registration
    from gymnasium.wrappers import common

    saved = (gymnasium.wrappers.TimeLimit, common.TimeLimit)
    had = (hasattr(registration, "TimeLimit"), hasattr(np, "bool8"))
    try:
        yield
    finally:
        gymnasium.wrappers.TimeLimit, common.TimeLimit = saved
        for module, name, existed in ((registration, "TimeLimit", had[0]), (np, "bool8", had[1])):
            if not existed and hasattr(module, name):
                delattr(module, name)
