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
