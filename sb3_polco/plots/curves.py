"""Learning curves like the paper's Fig. 11: reward, cost violation, cost and episode length over policy updates.

Each method is a group of run folders (one per seed) as :func:`sb3_polco.cli.training.train` writes them, each with a
``tb/`` folder of TensorBoard event files; the curves are the mean over the seeds with a ± one standard deviation
band.
"""

from __future__ import annotations

import glob
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sb3_polco.plots._deps import agg_figure, save_figure, style_context

#: (tag, axis label) of the default panels: Fig. 11's reward, violation Δ_C and length, plus the raw episode cost.
DEFAULT_METRICS: tuple[tuple[str, str], ...] = (
    ("rollout/ep_rew_mean", "episode reward $J_R$"),
    ("rollout/ep_cost_violation", r"cost violation $\Delta_C = J_C - h_C$"),
    ("rollout/ep_cost_mean", "episode cost $J_C$"),
    ("rollout/ep_len_mean", "episode length"),
)
#: Panels drawn with a dashed line at 0 (the constraint is met below it).
ZERO_LINE_TAGS = ("rollout/ep_cost_violation", "rollout/ep_est_cost_violation", "train/pcpo_b")
X_AXES = ("updates", "steps")
EVENT_GLOB = "events.out.tfevents.*"


@dataclass
class Scalars:
    """One tag of one run: env steps (sorted, unique) and values."""

    steps: np.ndarray
    values: np.ndarray


@dataclass
class Curve:
    """One method's curve of one tag: x grid, mean and std over ``n_runs`` runs."""

    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n_runs: int


def parse_run_spec(spec: str) -> tuple[str, list[Path]]:
    """``"LABEL=GLOB[,GLOB...]"`` (or a bare glob, labelled by itself) -> ``(label, run folders)``.

    :param spec: e.g. ``"POLCO=runs/x/pcpo-s*"``
    """
    label, sep, patterns = spec.partition("=")
    if not sep:
        label, patterns = spec, spec
    label = label.strip()
    runs: list[Path] = []
    for pattern in patterns.split(","):
        matches = sorted(glob.glob(os.path.expanduser(pattern.strip())))
        if not matches:
            raise FileNotFoundError(f"--run {spec!r}: no folder matches {pattern.strip()!r}")
        runs += [Path(m) for m in matches if Path(m).is_dir()]
    if not label or not runs:
        raise ValueError(f"--run {spec!r}: expected LABEL=GLOB naming run folders")
    return label, runs


def event_dir(run: str | os.PathLike) -> Path:
    """The folder of a run's TensorBoard events: the newest folder under ``run`` holding event files.

    ``polco train`` writes ``run/tb/<name>_1/events...``; SB3 adds ``_2``, ... when ``learn()`` starts again from
    scratch in the same folder, and then the newest is the run's current one.

    :param run: a run folder, its ``tb/`` folder, or a folder of event files
    """
    run = Path(run)
    if not run.is_dir():
        raise FileNotFoundError(f"run folder {str(run)!r} not found")
    folders = sorted({Path(f).parent for f in glob.glob(str(run / "**" / EVENT_GLOB), recursive=True)},
                     key=lambda folder: max(f.stat().st_mtime for f in folder.glob(EVENT_GLOB)))
    if not folders:
        raise FileNotFoundError(f"no TensorBoard event files under {str(run)!r} (expected {run}/tb/<name>_1/events...)")
    if len(folders) > 1:
        warnings.warn(f"{run}: {len(folders)} TensorBoard runs; using the newest, {folders[-1]}", stacklevel=2)
    return folders[-1]


def read_scalars(run: str | os.PathLike) -> dict[str, Scalars]:
    """Every scalar tag of a run (see :func:`event_dir`), read with TensorBoard's ``EventAccumulator``.

    :param run: a run folder
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    accumulator = EventAccumulator(str(event_dir(run)), size_guidance={"scalars": 0})  # 0: keep every point
    accumulator.Reload()
    out = {}
    for tag in accumulator.Tags()["scalars"]:
        by_step = {event.step: event.value for event in accumulator.Scalars(tag)}  # a rewritten step: last wins
        steps = np.array(sorted(by_step), dtype=np.int64)
        out[tag] = Scalars(steps, np.array([by_step[s] for s in steps], dtype=np.float64))
    return out


def batch_size_of(scalars: Mapping[str, Scalars]) -> int:
    """Env steps per policy update, inferred as the first logged step (SB3 logs after every update with
    ``log_interval=1``, which ``polco train`` uses).

    :param scalars: a run's tags (:func:`read_scalars`)
    """
    firsts = [int(s.steps[0]) for s in scalars.values() if len(s.steps) and s.steps[0] > 0]
    if not firsts:
        raise ValueError("cannot infer the batch size from a run without logged steps; pass batch_size")
    return min(firsts)


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` points (fewer at the start), so the curve keeps its length.

    :param values: one run's values
    :param window: points per average (1: unchanged)
    """
    if window <= 1:
        return values
    cumulative = np.concatenate([[0.0], np.cumsum(values)])
    end = np.arange(1, len(values) + 1)
    start = np.maximum(0, end - window)
    return (cumulative[end] - cumulative[start]) / (end - start)


def aggregate(runs: Sequence[Scalars], x_of=None) -> Curve:
    """Mean and std (over runs) of one tag, on the grid of the run with the fewest points.

    Runs logged at the same steps are compared point by point; otherwise each run is linearly interpolated onto
    that grid, cut to the x range every run covers.

    :param runs: the tag's scalars, one per run
    :param x_of: maps a run's index and steps to its x values (default: the steps)
    """
    xs = [np.asarray(x_of(i, run.steps) if x_of else run.steps, dtype=np.float64) for i, run in enumerate(runs)]
    shortest = min(range(len(runs)), key=lambda i: len(xs[i]))
    start, end = max(x[0] for x in xs), min(x[-1] for x in xs)
    grid = xs[shortest][(xs[shortest] >= start) & (xs[shortest] <= end)]
    if not len(grid):
        raise ValueError(f"the runs cover no common x range (from {start:g} to {end:g}): nothing to average")
    stacked = np.stack([np.interp(grid, x, run.values) for x, run in zip(xs, runs)])
    return Curve(grid, stacked.mean(axis=0), stacked.std(axis=0), len(runs))


#: (line style, marker) of the k-th method: lines that coincide stay told apart
LINE_STYLES = (("-", "o"), ("--", "s"), (":", "^"), ("-.", "D"), ((0, (5, 1, 1, 1)), "v"), ((0, (1, 1)), "x"))


def plot_curves(
    methods: Mapping[str, Sequence[str | os.PathLike]],
    out: str | os.PathLike,
    metrics: Sequence[str | tuple[str, str]] = DEFAULT_METRICS,
    x: str = "updates",
    batch_size: int | None = None,
    smoothing: int = 1,
    size_px: tuple[int, int] | None = None,
    dpi: int = 100,
    title: str | None = None,
    font_size: float | None = None,
) -> Path:
    """Draw one panel per metric, one line (mean over seeds) and band (± std) per method, and save the figure in the
    format its file name says (.png, .pdf, .svg). Each method has its own colour, line style and marker, so that
    lines that coincide stay apart in print and in grey.

    :param methods: label -> run folders (one per seed), e.g. ``{"POLCO": ["runs/pcpo-s0", "runs/pcpo-s1"]}``
    :param out: the PNG file
    :param metrics: scalar tags, or ``(tag, axis label)`` pairs (default: :data:`DEFAULT_METRICS`); a tag given
        that no run logged is refused (``ValueError`` listing the logged ones)
    :param x: "updates" (policy updates, as in Fig. 11) or "steps" (env steps)
    :param batch_size: env steps per update for ``x="updates"`` (default: inferred per run, :func:`batch_size_of`)
    :param smoothing: trailing moving-average window applied to each run before averaging (1: none)
    :param size_px: (width, height) of the PNG (default: 400 x 320 per panel)
    :param dpi: dots per inch
    :param title: figure title
    :param font_size: font size in points of every text (default: matplotlib's 10); e.g. 7 with a 3.3-inch wide
        ``size_px`` at ``dpi`` 300 for a paper column
    :return: the path written
    """
    if x not in X_AXES:
        raise ValueError(f"x={x!r}; expected one of {', '.join(X_AXES)}")
    if not methods:
        raise ValueError("no methods to plot: give at least one label with its run folders")
    if smoothing < 1:
        raise ValueError(f"smoothing={smoothing!r}; expected a window of at least 1")
    panels = [(m, m) if isinstance(m, str) else tuple(m) for m in metrics]
    if not panels:
        raise ValueError("no metrics to plot")
    data = {label: [read_scalars(run) for run in runs] for label, runs in methods.items()}
    for label, runs in data.items():
        if not runs:
            raise ValueError(f"method {label!r} has no run folders")
    if metrics is not DEFAULT_METRICS:
        _check_logged([tag for tag, _ in panels], data)

    width, height = size_px or (400 * len(panels), 320)
    with style_context(font_size):
        figure = agg_figure((width, height), dpi)
        axes = figure.subplots(1, len(panels), squeeze=False)[0]
        figure.set_layout_engine("constrained")
        for ax, (tag, ylabel) in zip(axes, panels):
            _draw_panel(ax, tag, ylabel, data, x, batch_size, smoothing)
        axes[0].legend(loc="best", fontsize="small")
        if title:
            figure.suptitle(title)
        return save_figure(figure, out, dpi)


def _check_logged(tags: Sequence[str], data: Mapping[str, list[dict[str, Scalars]]]) -> None:
    """Raise ``ValueError`` naming each of ``tags`` that no run of ``data`` logged, with the tags they did log: a
    misspelt metric would otherwise be an empty panel. (A default panel no run has keeps its "not logged" note.)"""
    logged = {tag for runs in data.values() for run in runs for tag, scalars in run.items() if len(scalars.steps)}
    missing = [tag for tag in tags if tag not in logged]
    if missing:
        raise ValueError(f"no run logged {', '.join(missing)}; the runs logged: {', '.join(sorted(logged)) or 'nothing'}")


def _draw_panel(ax, tag: str, ylabel: str, data: Mapping[str, list[dict[str, Scalars]]], x: str,
                batch_size: int | None, smoothing: int) -> None:
    drawn = False
    for color_index, (label, runs) in enumerate(data.items()):
        with_tag = [run for run in runs if tag in run and len(run[tag].steps)]
        if not with_tag:
            continue  # e.g. a baseline that does not log costs: no line, the legend says which methods have one
        if len(with_tag) < len(runs):
            warnings.warn(f"{label}: {len(runs) - len(with_tag)} of {len(runs)} runs do not log {tag}", stacklevel=3)
        series = [Scalars(run[tag].steps, smooth(run[tag].values, smoothing)) for run in with_tag]

        def x_of(i, steps, runs=with_tag):
            return steps if x == "steps" else steps / (batch_size or batch_size_of(runs[i]))

        curve = aggregate(series, x_of)
        color = f"C{color_index}"
        style = LINE_STYLES[color_index % len(LINE_STYLES)]
        ax.plot(curve.x, curve.mean, color=color, label=f"{label} (n={curve.n_runs})", linestyle=style[0],
                marker=style[1], markevery=max(1, len(curve.x) // 8), markersize=4)
        ax.fill_between(curve.x, curve.mean - curve.std, curve.mean + curve.std, color=color, alpha=0.25, linewidth=0)
        drawn = True
    if tag in ZERO_LINE_TAGS:
        ax.axhline(0.0, color="black", linestyle="--", linewidth=0.8)
    if not drawn:
        ax.text(0.5, 0.5, f"{tag}\nnot logged", ha="center", va="center", transform=ax.transAxes)
    ax.set_title(tag, fontsize="small")
    ax.set_ylabel(ylabel)
    ax.set_xlabel("policy updates" if x == "updates" else "env steps")
    ax.grid(alpha=0.3)
