"""``polco plot curves``, ``polco plot masks``, ``polco plot dashboard`` and ``polco render``: registered into
the ``polco`` CLI by :func:`register` (also runnable as ``python -m sb3_polco.plots``).

Each command takes the parsed arguments and returns an exit code; bad input raises ``ValueError`` /
``FileNotFoundError`` with a message for the user, and a missing optional package is reported the same way.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys

from sb3_polco.algos.defaults import ALGOS
from sb3_polco.cli.arguments import positive_int, seed_int
from sb3_polco.envs.registration import ENV_IDS
from sb3_polco.utils import check_output_dir, check_output_file


def _size(text: str) -> tuple[int, int]:
    """argparse type: ``WIDTHxHEIGHT`` in pixels."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels (e.g. 1600x320), got {text!r}") from None
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(f"expected a positive size, got {text!r}")
    return width, height


def _fps(text: str) -> float:
    """argparse type: frames per second, a finite number > 0 (``float`` alone accepts "nan" and "inf")."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite frame rate > 0 (e.g. 5), got {text!r}")
    return value


def _steps(text: str) -> list[int]:
    try:
        return [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated steps (e.g. 0,5,10), got {text!r}") from None


def _reports_missing_packages(command: str):
    """Print a missing optional package as ``polco COMMAND: error: ...`` (exit code 2) instead of a traceback."""

    def decorate(function):
        @functools.wraps(function)
        def run(args: argparse.Namespace) -> int:
            from sb3_polco.plots._deps import PlotDependencyError

            try:
                return function(args)
            except PlotDependencyError as error:
                print(f"polco {command}: error: {error}", file=sys.stderr)
                return 2

        return run

    return decorate


def _load_agent(args: argparse.Namespace):
    """``--model FILE`` loaded with ``--algo``'s class, or the ``--agent`` name."""
    from pathlib import Path

    if args.model is None:
        return args.agent
    if not Path(args.model).is_file():
        raise FileNotFoundError(f"model file {args.model!r} not found")
    from sb3_polco.cli.training import load_model
    from sb3_polco.envs.registration import kind_of

    return load_model(args.algo, args.model, kind=kind_of(args.env), unsafe_pickle=args.unsafe_pickle)


@_reports_missing_packages("plot curves")
def cmd_plot_curves(args: argparse.Namespace) -> int:
    """Learning curves of run folders grouped by method (Fig. 11)."""
    from sb3_polco.plots.curves import DEFAULT_METRICS, parse_run_spec, plot_curves

    check_output_file(args.out, args.overwrite)
    methods = {}
    for spec in args.run:
        label, runs = parse_run_spec(spec)
        if label in methods:  # a dict would keep only the last: one method's runs silently dropped
            raise ValueError(f"--run {spec!r}: label {label!r} given twice; give each method one --run "
                             "(several globs: LABEL=GLOB,GLOB)")
        methods[label] = runs
    metrics = [tag.strip() for tag in args.metrics.split(",") if tag.strip()] if args.metrics else DEFAULT_METRICS
    path = plot_curves(methods, args.out, metrics=metrics, x=args.x, batch_size=args.batch_size,
                       smoothing=args.smooth, size_px=args.size, dpi=args.dpi, title=args.title,
                       font_size=args.font_size)
    print(f"wrote {path} ({', '.join(f'{label}: {len(runs)} runs' for label, runs in methods.items())})")
    return 0


def cmd_plot_dashboard(args: argparse.Namespace) -> int:
    """Write the custom-scalars layout of docs/DASHBOARD.md under a TensorBoard log folder."""
    from pathlib import Path

    from sb3_polco.plots.dashboard import write_dashboard_layout

    # Checked first: TensorBoard's writer would fail on a file with an OSError (a traceback) or make folders first.
    check_output_dir(args.logdir, "--logdir")
    check_output_dir(Path(args.logdir) / args.name, "the layout's folder")
    folder = write_dashboard_layout(args.logdir, args.name)
    print(f"wrote the custom-scalars layout to {folder}; open: tensorboard --logdir {args.logdir} (CUSTOM SCALARS tab)")
    return 0


@_reports_missing_packages("plot masks")
def cmd_plot_masks(args: argparse.Namespace) -> int:
    """M̂_C and M_C along one episode (Fig. 4b)."""
    from sb3_polco.plots.episodes import make_actor, make_env, model_interpreter, record_episode
    from sb3_polco.plots.masks import plot_masks

    check_output_file(args.out, args.overwrite)
    agent = _load_agent(args)
    interpreter = args.interpreter or model_interpreter(agent)
    if interpreter is None:
        raise ValueError("give --interpreter FILE (or a --model whose policy has a learned interpreter)")
    env = make_env(args.env, args.split, args.data_dir, args.text_source, args.key, args.text, render_mode=None,
                   max_steps=args.max_steps)
    record = record_episode(env, make_actor(agent, env, args.seed, args.deterministic), args.seed, 0, interpreter)
    path = plot_masks(record, args.out, steps=args.steps, n_columns=args.columns, size_px=args.size, dpi=args.dpi)
    print(f'wrote {path}: "{record.mission}" ({record.key}), {record.length} steps')
    return 0


@_reports_missing_packages("render")
def cmd_render(args: argparse.Namespace) -> int:
    """A GIF or MP4 of episodes with the mask overlaid on the agent's view."""
    from sb3_polco.plots.episode_video import render_episodes

    check_output_file(args.out, args.overwrite)
    summary = render_episodes(
        _load_agent(args), args.env, args.out, episodes=args.episodes, seed=args.seed, split=args.split,
        data_dir=args.data_dir, text_source=args.text_source, key=args.key, text=args.text,
        interpreter=args.interpreter, mask=args.mask, fps=args.fps, deterministic=args.deterministic,
        max_steps=args.max_steps,
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"wrote {summary['out']}: {summary['frames']} frames, overlay: {summary['mask']} mask")
        for i, episode in enumerate(summary["episodes"]):
            print(f'  episode {i + 1}: "{episode["mission"]}" ({episode["key"]}): {episode["length"]} steps, '
                  f"reward {episode['reward']:g}, cost {episode['cost']:g} (h_C {episode['cost_limit']:g})")
    return 0


def _add_episode_args(parser: argparse.ArgumentParser, default_agent: str | None) -> None:
    parser.add_argument("--env", default="HazardWorld-Budgetary-v0", choices=tuple(ENV_IDS), help="environment id")
    parser.add_argument("--split", default="test", choices=("train", "test"), help="constraint texts to use")
    parser.add_argument("--data-dir", default=None,
                        help="folder of the crowd-sourced JSON files (default: $POLCO_DATA_DIR, else synthetic texts)")
    parser.add_argument("--text-source", default="auto", choices=("auto", "crowd", "synthetic"))
    parser.add_argument("--seed", type=seed_int, default=0, help="episode k is reset with seed + k")
    parser.add_argument("--key", default=None, help="only this constraint (dataset key, e.g. lava3, agrasslava)")
    parser.add_argument("--text", default=None, help="play this constraint text (needs --key, its ground truth)")
    who = parser.add_mutually_exclusive_group(required=default_agent is None)
    who.add_argument("--model", default=None, help="a model.zip from `polco train`")
    who.add_argument("--agent", default=default_agent, choices=("random", "oracle"))
    parser.add_argument("--algo", default="pcpo", choices=ALGOS, help="algorithm of --model")
    parser.add_argument("--unsafe-pickle", action="store_true",
                        help="open --model with cloudpickle, which runs any code the file holds: only for a file "
                             "you trust that is refused without it")
    parser.add_argument("--interpreter", default=None,
                        help="interpreter file for M̂_C (default: the one inside --model, if any)")
    parser.add_argument("--deterministic", action="store_true", help="models: greedy actions instead of samples")
    parser.add_argument("--max-steps", type=positive_int, default=None,
                        help="truncate episodes after this many steps (default: 200)")
    parser.add_argument("--out", required=True, help="the file to write")
    parser.add_argument("--overwrite", action="store_true", help="replace --out if it exists")


def register(subparsers) -> None:
    """Add ``plot`` (``curves``, ``masks``) and ``render`` to the ``polco`` subcommands.

    :param subparsers: the object returned by ``parser.add_subparsers()``
    """
    plot = subparsers.add_parser("plot", help="learning curves (Fig. 11), interpreter masks (Fig. 4b), dashboard layout",
                                 description="Needs the plots extra: pip install sb3_polco[plots].")
    plots = plot.add_subparsers(dest="plot_command", required=True)

    curves = plots.add_parser(
        "curves", help="reward, cost violation, cost and length over policy updates, mean ± std over seeds",
        description="Read the TensorBoard logs of run folders (OUT/tb/ of `polco train`) and draw one line per "
                    "method with a ± std band over its runs, e.g. --run 'POLCO=runs/x/pcpo-s*' "
                    "--run 'PN w/ TRPO=runs/x/trpo-s*'.")
    curves.add_argument("--run", action="append", required=True, metavar="LABEL=GLOB[,GLOB]",
                        help="a method and its run folders (repeat for each method)")
    curves.add_argument("--out", required=True, help="image file to write (.png, .pdf, .svg)")
    curves.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    curves.add_argument("--metrics", default=None,
                        help="comma-separated scalar tags (default: rollout/ep_rew_mean, rollout/ep_cost_violation, "
                             "rollout/ep_cost_mean, rollout/ep_len_mean)")
    curves.add_argument("--x", default="updates", choices=("updates", "steps"), help="x axis")
    curves.add_argument("--batch-size", type=positive_int, default=None,
                        help="env steps per update (default: the first logged step of each run)")
    curves.add_argument("--smooth", type=positive_int, default=1, help="moving-average window per run")
    curves.add_argument("--title", default=None)
    curves.add_argument("--size", type=_size, default=None, help="WIDTHxHEIGHT in pixels (default: 400x320 per panel)")
    curves.add_argument("--dpi", type=positive_int, default=100)
    curves.add_argument("--font-size", type=float, default=None,
                        help="points (default 10); a paper column: --size 990x600 --dpi 300 --font-size 7")
    curves.set_defaults(func=cmd_plot_curves)

    masks = plots.add_parser(
        "masks", help="the 7x7 view, predicted M̂_C and true M_C at several steps of one episode",
        description="Play one episode (reset with --seed) with --agent (default: oracle) or --model and show the "
                    "interpreter's mask next to the ground truth.")
    _add_episode_args(masks, default_agent="oracle")
    masks.add_argument("--steps", type=_steps, default=None, help="comma-separated steps to show (default: spread)")
    masks.add_argument("--columns", type=positive_int, default=8, help="number of steps when --steps is not given")
    masks.add_argument("--size", type=_size, default=None, help="WIDTHxHEIGHT in pixels")
    masks.add_argument("--dpi", type=positive_int, default=100)
    masks.set_defaults(func=cmd_plot_masks)

    dashboard = plots.add_parser(
        "dashboard", help="write the TensorBoard custom-scalars layout (docs/DASHBOARD.md) under a log folder",
        description="Writes LOGDIR/NAME/events... holding only the layout; TensorBoard's CUSTOM SCALARS tab then "
                    "shows reward, violations, the PCPO step and the critics of every run under LOGDIR.")
    dashboard.add_argument("--logdir", default="runs", help="the folder given to tensorboard --logdir")
    dashboard.add_argument("--name", default="dashboard", help="run folder of the layout")
    dashboard.set_defaults(func=cmd_plot_dashboard)

    render = subparsers.add_parser(
        "render", help="a GIF/MP4 of episodes with the constraint mask over the agent's view",
        description="Play episodes with --model or --agent and write the env's rgb_array frames, the mask "
                    "(predicted M̂_C if an interpreter is available, else the true M_C) tinted red over the 7x7 view, "
                    "with the text, step, reward and cost. Needs pip install sb3_polco[plots]; MP4 also imageio[ffmpeg].")
    _add_episode_args(render, default_agent=None)
    render.add_argument("--episodes", type=positive_int, default=1)
    render.add_argument("--mask", default="auto", choices=("auto", "predicted", "true", "none"),
                        help="overlay (auto: predicted if there is an interpreter, else true)")
    render.add_argument("--fps", type=_fps, default=5.0, help="frames per second (default: 5)")
    render.add_argument("--json", action="store_true", help="print a JSON summary")
    render.set_defaults(func=cmd_render)
