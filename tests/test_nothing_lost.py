"""No command replaces a file without --overwrite, output paths are checked before the work, user errors are one line
with exit status 2, and Ctrl-C is one line and leaves no half-written file."""

import os
import signal
import subprocess
import sys
import time

import pytest

from sb3_polco.cli.main import main


def _one_line_error(capsys, *fragments):
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in err, err


def test_pretrain_never_replaces_a_file_and_checks_out_first(tmp_path, capsys):
    model = tmp_path / "model.zip"
    model.write_bytes(b"a trained model")
    args = ["pretrain", "--kind", "budgetary", "--text-source", "synthetic", "--trajectories", "5000"]
    start = time.perf_counter()
    assert main([*args, "--out", str(model)]) == 2
    assert time.perf_counter() - start < 5  # refused before a 5,000-trajectory Stage 1, not after it
    _one_line_error(capsys, "exists; pass --overwrite")
    assert model.read_bytes() == b"a trained model"

    assert main([*args, "--out", str(tmp_path)]) == 2
    _one_line_error(capsys, "is a folder")
    assert main([*args, "--out", str(model / "sub.pt")]) == 2
    _one_line_error(capsys, "is a file, not a folder")


def test_pretrain_overwrite_replaces(tmp_path, capsys):
    out = tmp_path / "interpreter.pt"
    out.write_bytes(b"old")
    assert main(["pretrain", "--kind", "budgetary", "--text-source", "synthetic", "--trajectories", "8",
                 "--out", str(out), "--overwrite", "--json"]) == 0
    assert out.read_bytes() != b"old"


def test_train_checks_its_run_folder_first(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["train", "--ground-truth", "--timesteps", "32", "--out", str(afile / "sub")]) == 2
    _one_line_error(capsys, "is a file, not a folder")
    assert main(["train", "--ground-truth", "--timesteps", "32", "--out", str(afile)]) == 2
    _one_line_error(capsys, "is a file, not a folder")
    assert main(["reproduce", "table2a", "--timesteps", "32", "--out", str(afile / "sub")]) == 2
    _one_line_error(capsys, "is a file, not a folder")


def test_rollout_png_is_not_replaced(tmp_path, capsys):
    png = tmp_path / "start.png"
    png.write_bytes(b"mine")
    assert main(["rollout", "--episodes", "1", "--text-source", "synthetic", "--render-png", str(png)]) == 2
    _one_line_error(capsys, "exists; pass --overwrite")
    assert png.read_bytes() == b"mine"


def test_plot_curves_writes_the_format_its_name_says(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from sb3_polco.cli.training import TrainSettings, train

    run = tmp_path / "run"
    train(TrainSettings(ground_truth=True, n_envs=2, timesteps=64, eval_episodes=2, text_source="synthetic",
                        algo_kwargs={"n_steps": 16, "batch_size": 32}, out=str(run)), progress=False)
    pdf = tmp_path / "curves.pdf"
    assert main(["plot", "curves", "--run", f"POLCO={run}", "--out", str(pdf)]) == 0
    assert pdf.read_bytes().startswith(b"%PDF")
    capsys.readouterr()
    assert main(["plot", "curves", "--run", f"POLCO={run}", "--out", str(pdf)]) == 2
    _one_line_error(capsys, "exists; pass --overwrite")


def test_ctrl_c_is_one_line_and_leaves_no_half_written_file(tmp_path):
    out = tmp_path / "run"
    process = subprocess.Popen(
        [sys.executable, "-m", "sb3_polco", "train", "--ground-truth", "--timesteps", "10000000", "--n-envs", "4",
         "--text-source", "synthetic", "--out", str(out), "--hyperparams", "n_steps:64", "batch_size:256"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": os.getcwd()},
        # A suite started in the background of a non-interactive shell inherits SIGINT ignored, and Python then
        # keeps it ignored: give the child the default disposition, as a terminal's Ctrl-C finds it.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not any((out / "tb").glob("**/events*")) and time.monotonic() < deadline:  # training has begun
        time.sleep(0.2)
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "polco train: interrupted", err
    assert not (out / "model.zip").exists()
    assert not [path for path in out.rglob("*") if path.name.startswith(".") and ".tmp" in path.name]
