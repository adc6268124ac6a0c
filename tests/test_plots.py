"""Plots, videos and the TensorBoard summaries: learning curves from real event files, interpreter masks and GIFs
from the real env, the hyperparameter text summary, the dashboard layout, and the errors for missing packages."""

import json
import os
import sys

import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import configure
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

import sb3_polco  # noqa: F401  (registers the envs)
from sb3_polco import PCPO, TRPO, HazardWorldVecEnv
from sb3_polco.algos.common.hparams import HyperparameterSummaryCallback, hyperparameter_markdown
from sb3_polco.cli.training import TrainSettings
from sb3_polco.envs.rendering import view_cells
from sb3_polco.interpreter.io import save_interpreter
from sb3_polco.interpreter.model import ConstraintInterpreter, default_config
from sb3_polco.plots.__main__ import main
from sb3_polco.plots._deps import PlotDependencyError
from sb3_polco.plots.curves import aggregate, event_dir, plot_curves, read_scalars
from sb3_polco.plots.dashboard import DASHBOARD_LAYOUT, write_dashboard_layout
from sb3_polco.plots.episode_video import VideoWriter, overlay_mask, render_episodes
from sb3_polco.plots.episodes import make_actor, make_env, record_episode
from sb3_polco.plots.masks import plot_masks, render_view
from sb3_polco.text import SyntheticTextSource, Vocabulary

BUDGETARY = "HazardWorld-Budgetary-v0"
TINY = dict(n_steps=10, batch_size=20, seed=0)  # 2 envs x 10 steps per update


@pytest.fixture
def Image():
    """PIL's Image module, for tests that draw with matplotlib (Pillow comes with it); they skip without it."""
    pytest.importorskip("matplotlib")
    return pytest.importorskip("PIL.Image")


def untrained_interpreter(kind: str) -> ConstraintInterpreter:
    source = SyntheticTextSource(kind)
    torch.manual_seed(0)
    return ConstraintInterpreter(default_config(kind), Vocabulary.build([t for k in source.keys for t in source.texts(k)]))


def tiny_learn(folder, algo=PCPO, seed=0, callback=None, **policy_kwargs):
    """A real ``learn()`` of 3 updates on 20-step episodes, logged like ``polco train`` (folder/tb/<name>_1/)."""
    env = HazardWorldVecEnv("budgetary", 2, seed=seed, max_episode_steps=20)
    model = algo("PolcoPolicy", env, policy_kwargs=policy_kwargs or dict(ground_truth=True),
                 tensorboard_log=str(folder / "tb"), **{**TINY, "seed": seed})
    return model.learn(3 * 20, callback=callback, tb_log_name="run")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two PCPO seeds and one TRPO run (ground-truth PolcoPolicy), one PCPO run with a learned interpreter and the
    hyperparameter callback."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("runs")
    for seed in (0, 1):
        tiny_learn(root / f"pcpo-s{seed}", seed=seed)
    # Another seed than the PCPO runs: on these tiny runs the same seed can give the same curves, and a line
    # drawn over another would hide it.
    tiny_learn(root / "trpo-s2", algo=TRPO, seed=2)
    callback = HyperparameterSummaryCallback(settings=TrainSettings(n_envs=2, timesteps=60))
    model = tiny_learn(root / "interp", callback=callback, interpreter=untrained_interpreter("budgetary"))
    torch.set_num_threads(threads)
    return root, model, callback


def png_size(path):
    from PIL import Image

    with Image.open(path) as image:
        return image.size


def write_run(folder, values, steps):
    """A run written with SB3's logger (known values)."""
    logger = configure(str(folder / "tb" / "run_1"), ["tensorboard"])
    for step, value in zip(steps, values):
        logger.record("rollout/ep_rew_mean", value)
        logger.dump(step)
    logger.close()


# --------------------------------------------------------------------------------------------------- curves
def test_read_scalars_and_mean_std_over_seeds(tmp_path):
    write_run(tmp_path / "a", [1.0, 2.0, 3.0], [100, 200, 300])
    write_run(tmp_path / "b", [3.0, 4.0, 7.0], [100, 200, 300])
    scalars = [read_scalars(tmp_path / name)["rollout/ep_rew_mean"] for name in "ab"]
    np.testing.assert_array_equal(scalars[0].steps, [100, 200, 300])
    curve = aggregate(scalars, lambda i, steps: steps / 100)  # x in updates
    np.testing.assert_allclose(curve.x, [1, 2, 3])
    np.testing.assert_allclose(curve.mean, [2, 3, 5])
    np.testing.assert_allclose(curve.std, [1, 1, 2])
    # A run logged on a coarser grid is interpolated onto it, never extrapolated beyond the common range.
    write_run(tmp_path / "c", [0.0, 10.0], [100, 250])
    curve = aggregate([*scalars, read_scalars(tmp_path / "c")["rollout/ep_rew_mean"]])
    np.testing.assert_allclose(curve.x, [100, 250])
    np.testing.assert_allclose(curve.mean, [(1 + 3 + 0) / 3, (2.5 + 5.5 + 10) / 3])


def test_event_dir_takes_the_newest_run_and_names_a_missing_one(tmp_path):
    (tmp_path / "empty" / "tb").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="no TensorBoard event files"):
        event_dir(tmp_path / "empty")
    write_run(tmp_path / "r", [1.0], [10])
    (tmp_path / "r" / "tb" / "run_1").rename(tmp_path / "r" / "tb" / "run_2")
    write_run(tmp_path / "r", [5.0], [10])  # a second learn() from scratch in the same folder: run_1 is older here
    for name, mtime in (("run_1", 1_000_000), ("run_2", 2_000_000)):
        (events,) = (tmp_path / "r" / "tb" / name).glob("events*")
        os.utime(events, (mtime, mtime))
    with pytest.warns(UserWarning, match="2 TensorBoard runs; using the newest"):
        assert event_dir(tmp_path / "r").name == "run_2"
    with pytest.warns(UserWarning):
        assert read_scalars(tmp_path / "r")["rollout/ep_rew_mean"].values.tolist() == [1.0]


def test_plot_curves_writes_a_png_of_the_asked_size(runs, tmp_path, Image):
    root, _, _ = runs
    methods = {"POLCO": [root / "pcpo-s0", root / "pcpo-s1"], "PN w/ TRPO": [root / "trpo-s2"]}
    path = plot_curves(methods, tmp_path / "curves.png", title="tiny")
    assert png_size(path) == (4 * 400, 320)  # 4 panels, 400 x 320 each
    with Image.open(path) as image:
        pixels = np.asarray(image.convert("RGB")).reshape(-1, 3).astype(int)
    for color in ((31, 119, 180), (255, 127, 14)):  # matplotlib's C0 and C1: both methods have a line
        assert (np.abs(pixels - color).sum(axis=1) < 10).sum() > 100
    assert png_size(plot_curves(methods, tmp_path / "small.png", metrics=["train/pcpo_b"], x="steps",
                                size_px=(500, 300))) == (500, 300)


def test_polco_plot_curves_command(runs, tmp_path, capsys, Image):
    root, _, _ = runs
    out = tmp_path / "cli.png"
    assert main(["plot", "curves", "--run", f"POLCO={root}/pcpo-s*", "--run", f"TRPO={root}/trpo-s*",
                 "--out", str(out), "--size", "800x250", "--smooth", "2"]) == 0
    assert "POLCO: 2 runs" in capsys.readouterr().out
    assert png_size(out) == (800, 250)
    assert main(["plot", "curves", "--run", f"X={tmp_path}/nothing*", "--out", str(tmp_path / "other.png")]) == 2
    assert "no folder matches" in capsys.readouterr().err



def test_curves_refuse_a_label_given_twice_and_a_metric_no_run_logged(tmp_path, capsys, Image):
    for name in ("a", "b"):
        write_run(tmp_path / name, [1.0, 2.0], [10, 20])
    out = tmp_path / "c.png"
    # A dict of the labels would keep one --run of the two: half the runs dropped without a word.
    assert main(["plot", "curves", "--run", f"A={tmp_path}/a", "--run", f"A={tmp_path}/b", "--out", str(out)]) == 2
    assert "label 'A' given twice" in capsys.readouterr().err
    assert main(["plot", "curves", "--run", f"A={tmp_path}/a", "--metrics", "foo/bar,rollout/ep_rew_mean",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no run logged foo/bar; the runs logged: rollout/ep_rew_mean" in err and err.count("\n") == 1
    assert not out.exists()


# ---------------------------------------------------------------------------------------------------- masks
@pytest.mark.parametrize("kind", ["budgetary", "sequential"])
def test_plot_masks_from_a_real_episode(kind, tmp_path, Image):
    env = make_env(f"HazardWorld-{kind.capitalize()}-v0", text_source="synthetic", render_mode=None)
    record = record_episode(env, make_actor("oracle", env), seed=3, interpreter=untrained_interpreter(kind))
    assert record.length == len(record.steps) - 1 > 0
    for state in record.steps:
        assert state.predicted_mask.shape == state.true_mask.shape == (7, 7)
        assert 0.0 <= state.predicted_mask.min() <= state.predicted_mask.max() <= 1.0
    assert record.steps[-1].violations == sum(state.cost for state in record.steps)
    path = plot_masks(record, tmp_path / "masks.png", steps=[0, 1, record.length])
    assert png_size(path) == (3 * 180, 3 * 180 + 60)  # 3 steps x (view, predicted, true) + title
    with pytest.raises(ValueError, match="steps"):
        plot_masks(record, tmp_path / "bad.png", steps=[record.length + 1])


def test_render_view_draws_the_agent_at_the_bottom_centre_facing_up():
    env = make_env(BUDGETARY, text_source="synthetic", render_mode=None)
    obs, _ = env.reset(seed=0)
    picture = render_view(obs["image"], tile_size=16)
    assert picture.shape == (112, 112, 3)
    agent_tile = picture[6 * 16:7 * 16, 3 * 16:4 * 16]
    red = (agent_tile[..., 0] > 200) & (agent_tile[..., 1] < 60)
    widths = red.sum(axis=1)[red.any(axis=1)]
    assert len(widths) > 4 and widths[0] < widths[-1]  # a triangle with its tip at the top
    assert not ((picture[..., 0] > 200) & (picture[..., 1] < 60)).sum() > red.sum()  # and nowhere else


def test_masks_command_with_a_text_of_ones_own(tmp_path, capsys, Image):
    interpreter = save_interpreter(untrained_interpreter("budgetary"), tmp_path / "interp.pt")
    out = tmp_path / "m.png"
    args = ["plot", "masks", "--env", BUDGETARY, "--text-source", "synthetic", "--key", "lava1",
            "--text", "Never walk on lava more than once.", "--interpreter", str(interpreter), "--out", str(out),
            "--columns", "4"]
    assert main(args) == 0
    assert '"Never walk on lava more than once." (lava1)' in capsys.readouterr().out
    assert png_size(out) == (4 * 180, 3 * 180 + 60)
    assert main([*args[:-4], "--out", str(out), "--overwrite"]) == 0  # default columns
    assert main(["plot", "masks", "--env", "HazardWorld-Sequential-v0", "--interpreter", str(interpreter),
                 "--out", str(tmp_path / "other.png")]) == 2
    assert "trained for budgetary constraints" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------------- video
def changed_cells(before: np.ndarray, after: np.ndarray, tile: int = 32) -> set[tuple[int, int]]:
    diff = np.any(before != after, axis=-1).reshape(13, tile, 13, tile).any(axis=(1, 3))  # [y, x] per cell
    return {(int(x), int(y)) for y, x in zip(*np.nonzero(diff))}


def cell_of(x: int, y: int, tile: int = 32):
    return slice(y * tile, (y + 1) * tile), slice(x * tile, (x + 1) * tile)


def forbidden_in_view(base, agent_pos, agent_dir) -> set[tuple[int, int]]:
    """The env's forbidden cells among the cells rendering.view_cells highlights: independent of the overlay's code."""
    return {(x, y) for x, y in view_cells(agent_pos, agent_dir) if 0 <= x < 13 and 0 <= y < 13 and base.forbidden_map[x, y]}


@pytest.mark.parametrize("agent", ["random", "oracle"])
def test_overlay_tints_exactly_the_forbidden_cells_of_the_view(agent):
    env = make_env(BUDGETARY, text_source="synthetic", max_steps=60)
    record = record_episode(env, make_actor(agent, env, seed=0), seed=0, frames=True)
    base, checked = env.unwrapped, 0
    for state in record.steps:  # budgetary: the forbidden cells (the entity's) do not change in an episode
        tinted = overlay_mask(state.frame, state.agent_pos, state.agent_dir, state.true_mask)
        expected = forbidden_in_view(base, state.agent_pos, state.agent_dir)
        assert changed_cells(state.frame, tinted) == expected
        for x, y in expected:
            assert tinted[cell_of(x, y)][..., 0].mean() > state.frame[cell_of(x, y)][..., 0].mean() + 20
            checked += 1
    assert checked > 0
    # Half the probability, half the tint.
    state = next(s for s in record.steps if s.true_mask.any())
    x, y = sorted(forbidden_in_view(base, state.agent_pos, state.agent_dir))[0]
    lift = [overlay_mask(state.frame, state.agent_pos, state.agent_dir, state.true_mask * p)[cell_of(x, y)][..., 0]
            .astype(float).mean() - state.frame[cell_of(x, y)][..., 0].mean() for p in (0.5, 1.0)]
    assert lift[0] == pytest.approx(lift[1] / 2, rel=0.1)


def first_seed_with_forbidden_cell_in_view(env) -> int:
    for seed in range(50):
        _, info = env.reset(seed=seed)
        if info["constraint_mask"].any():
            return seed
    raise AssertionError("no start state with a forbidden cell in view")


def test_render_gif_has_one_frame_per_state_and_the_overlay(tmp_path, Image):
    env = make_env(BUDGETARY, text_source="synthetic")
    seed = first_seed_with_forbidden_cell_in_view(env)
    env.reset(seed=seed)
    plain, base = env.render(), env.unwrapped
    forbidden = forbidden_in_view(base, base.agent_pos, base.agent_dir)
    summary = render_episodes("oracle", BUDGETARY, tmp_path / "ep.gif", episodes=2, seed=seed,
                              text_source="synthetic", mask="true")
    lengths = [episode["length"] for episode in summary["episodes"]]
    assert summary["frames"] == sum(length + 1 for length in lengths)
    with Image.open(tmp_path / "ep.gif") as gif:
        assert gif.n_frames == summary["frames"]
        assert gif.size == (416, 416 + 64)  # the env's 13 x 32 px render plus the caption band
        first = np.asarray(gif.convert("RGB"))
    assert (first[416:] < 100).all(axis=-1).sum() > 100  # the caption's text is drawn
    for x, y in forbidden:
        assert first[cell_of(x, y)][..., 0].mean() > plain[cell_of(x, y)][..., 0].mean() + 20  # red where M_C = 1
    diff = np.abs(first[:416].astype(int) - plain).sum(axis=-1) > 30
    outside = np.ones((416, 416), dtype=bool)
    for x, y in forbidden:
        outside[cell_of(x, y)] = False
    assert diff[outside].mean() < 0.01  # elsewhere the GIF is the plain render (up to the palette)


def test_render_command_and_a_model(runs, tmp_path, capsys, Image):
    _, model, _ = runs
    # A model with a learned interpreter: the overlay is its own M̂_C.
    env = make_env(BUDGETARY, text_source="synthetic", max_steps=30)
    record = record_episode(env, make_actor(model, env), seed=0, interpreter=model.policy.interpreter)
    assert record.predicted_cost_limit is not None and record.length >= 1
    path = tmp_path / "model.zip"
    model.save(path)
    assert main(["render", "--model", str(path), "--env", BUDGETARY, "--text-source", "synthetic", "--key", "lava0",
                 "--max-steps", "12", "--out", str(tmp_path / "m.gif"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["mask"] == "predicted" and summary["episodes"][0]["key"] == "lava0"
    assert summary["frames"] == summary["episodes"][0]["length"] + 1 <= 13
    assert main(["render", "--agent", "random", "--out", str(tmp_path / "x.avi")]) == 2
    assert ".gif or .mp4" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------- tensorboard
def test_hyperparameter_summary_is_in_the_event_file(runs):
    root, _, callback = runs
    accumulator = EventAccumulator(str(event_dir(root / "interp")))
    accumulator.Reload()
    (event,) = accumulator.Tensors("hyperparameters/text_summary")
    text = event.tensor_proto.string_val[0].decode()
    assert event.step == 0 and text == callback.text
    for row in ("| `algorithm` | PCPO |", "| `cost_gamma` | 1 |", "| `projection` | kl |", "| `n_envs` | 2 |",
                "| `class` | PolcoPolicy |", "| `kind` | budgetary |", "| `vocabulary_size` |", "| `timesteps` | 60 |"):
        assert row in text
    assert "state_dict" not in text and "tokens" not in text and len(text) < 10_000  # a summary, not the weights
    plugins = {value.metadata.plugin_data.plugin_name for file in event_dir(root / "interp").glob("events*")
               for e in EventFileLoader(str(file)).Load() for value in e.summary.value}
    assert "hparams" in plugins  # the HPARAMS tab
    env = HazardWorldVecEnv("budgetary", 2, seed=0)
    ground_truth = hyperparameter_markdown(TRPO("PolcoPolicy", env, policy_kwargs=dict(ground_truth=True), **TINY))
    assert "| `ground_truth` | True |" in ground_truth and "### Constraint interpreter" not in ground_truth


def test_dashboard_layout_names_only_logged_scalars(runs, tmp_path):
    root, _, _ = runs
    logged = set(read_scalars(root / "interp"))
    layout_tags = {tag.strip("^$") for charts in DASHBOARD_LAYOUT.values() for _, tags in charts.values() for tag in tags}
    assert layout_tags <= logged, layout_tags - logged
    folder = write_dashboard_layout(tmp_path)
    tags = {value.tag for file in folder.glob("events*") for e in EventFileLoader(str(file)).Load()
            for value in e.summary.value}
    assert "custom_scalars__config__" in tags



def test_dashboard_refuses_a_file_as_its_log_folder(tmp_path, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_text("not a folder")
    for logdir in (notes, notes / "sub"):
        assert main(["plot", "dashboard", "--logdir", str(logdir)]) == 2
        err = capsys.readouterr().err
        assert f"{notes} is a file, not a folder" in err and err.count("\n") == 1
    assert notes.read_text() == "not a folder"


@pytest.mark.parametrize("fps", ["nan", "inf", "0", "-2", "x"])
def test_render_refuses_a_frame_rate_that_is_not_finite_and_positive(tmp_path, capsys, fps):
    with pytest.raises(SystemExit) as exit_info:
        main(["render", "--agent", "random", "--fps", fps, "--out", str(tmp_path / "x.gif")])
    assert exit_info.value.code == 2
    assert f"argument --fps: expected a finite frame rate > 0 (e.g. 5), got {fps!r}" in capsys.readouterr().err
    with pytest.raises(ValueError, match="expected a finite positive number"):
        VideoWriter(tmp_path / "x.gif", fps=float("nan") if fps == "x" else float(fps))
    assert not (tmp_path / "x.gif").exists()


def test_render_names_the_keys_of_the_env_kind(tmp_path, capsys):
    assert main(["render", "--agent", "random", "--env", "HazardWorld-Lavawall-v0", "--key", "foo9",
                 "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err
    assert "unknown lavawall constraint key 'foo9'; the lavawall keys are lava0, lava1" in err
    assert "keys=" not in err and err.count("\n") == 1


# ----------------------------------------------------------------------------------------- missing packages
def test_missing_matplotlib_gives_the_install_hint(runs, monkeypatch, tmp_path, capsys):
    root, _, _ = runs
    for name in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(PlotDependencyError, match=r"pip install sb3_polco\[plots\]"):
        plot_curves({"A": [root / "pcpo-s0"]}, tmp_path / "x.png")
    assert main(["plot", "curves", "--run", f"A={root}/pcpo-s0", "--out", str(tmp_path / "x.png")]) == 2
    assert "pip install sb3_polco[plots]" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_missing_pillow_or_ffmpeg_gives_the_install_hint(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(PlotDependencyError, match=r"imageio\[ffmpeg\]"):
        VideoWriter(tmp_path / "x.mp4")
    for name in ("PIL", "PIL.Image", "PIL.ImageDraw", "PIL.ImageFont"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(PlotDependencyError, match=r"pip install sb3_polco\[plots\]"):
        VideoWriter(tmp_path / "x.gif")


def test_curves_tell_methods_apart_and_take_a_font_size(runs, tmp_path):
    from sb3_polco.plots import curves

    root, _, _ = runs
    captured = []
    original = curves._draw_panel

    def capture(ax, *args):
        original(ax, *args)
        captured.append(ax)

    curves._draw_panel = capture
    try:
        curves.plot_curves({"POLCO": sorted(root.glob("pcpo-s*")), "TRPO": sorted(root.glob("trpo-s*"))},
                           tmp_path / "c.svg", metrics=["rollout/ep_rew_mean"], font_size=7)
    finally:
        curves._draw_panel = original
    lines = [line for line in captured[0].get_lines() if line.get_label().startswith(("POLCO", "TRPO"))]
    assert len({(line.get_linestyle(), line.get_marker()) for line in lines}) == 2  # one style per method
    assert captured[0].title.get_fontsize() < 7  # "small" relative to the 7-point base
    assert (tmp_path / "c.svg").read_text().lstrip().startswith("<?xml")
    import matplotlib

    assert matplotlib.rcParams["font.size"] == 10.0  # nothing global changed
