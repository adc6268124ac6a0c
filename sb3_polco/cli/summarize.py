"""``polco summarize``: one table over several runs (seeds) of their test-split evaluations.

Each input is a run folder of ``polco train`` (its ``eval.json``), that ``eval.json`` itself, or what
``polco evaluate --json`` printed. The table has a row per input and their mean ± std (population std, ddof 0,
as :mod:`sb3_polco.reproduce.report`), overall and per group (h_C, d or key).
"""

from __future__ import annotations

import json
from pathlib import Path

from sb3_polco.reproduce.execute import EVAL_FILE
from sb3_polco.reproduce.report import group_order, seed_stats

#: metrics over all episodes, in table order
OVERALL = ("J_R", "delta_C", "delta_RC", "violation_rate", "ep_len")
#: metrics per group
PER_GROUP = ("J_R", "delta_C", "violation_rate")


def load_evaluation(path: str | Path) -> dict:
    """The summary (``overall`` and one ``by_<group>``) of a run folder, its ``eval.json``, or an evaluation file.

    :raises FileNotFoundError: ``path`` is neither a file nor a folder holding ``eval.json``
    :raises ValueError: the file is not JSON, or holds no evaluation summary
    """
    path = Path(path)
    file = evaluation_file(path)
    if not file.is_file():
        where = f"folder {str(path)!r} has no {EVAL_FILE}" if path.is_dir() else f"{str(path)!r} not found"
        raise FileNotFoundError(where)
    try:
        data = json.loads(file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{file}: not a JSON file ({error})") from None
    summary = data.get("summary", data) if isinstance(data, dict) else None
    if not isinstance(summary, dict) or not isinstance(summary.get("overall"), dict):
        raise ValueError(f"{file}: no evaluation summary (expected the eval.json of polco train or the output of "
                         "polco evaluate --json)")
    _check_metrics(file, "overall", summary["overall"], OVERALL + (("oracle_J_R",) if "oracle_J_R" in
                                                                  summary["overall"] else ()))
    field = group_field(summary)
    if field is not None:
        groups = summary[field]
        if not isinstance(groups, dict):
            raise ValueError(f"{file}: {field} is {_shown(groups)}, expected an object of groups (label -> metrics)")
        for label, metrics in groups.items():
            if not isinstance(metrics, dict):
                raise ValueError(f"{file}: {field}.{label} is {_shown(metrics)}, expected an object of metrics")
            _check_metrics(file, f"{field}.{label}", metrics, PER_GROUP)
    return summary


def _shown(value) -> str:
    """A JSON value as a message shows it: as JSON, cut short."""
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_metrics(file: Path, where: str, metrics: dict, names: tuple[str, ...]) -> None:
    """Raise ``ValueError`` naming ``file`` and the field unless ``metrics`` holds every one of ``names`` as a
    number (checked on load: a bad value would otherwise fail in the averaging, without the file's name)."""
    missing = [m for m in names if m not in metrics]
    if missing:
        raise ValueError(f"{file}: {'its summary' if where == 'overall' else where} lacks {', '.join(missing)}")
    for name in names:
        value = metrics[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{file}: {where}.{name} is {_shown(value)}, expected a number")


def group_field(summary: dict) -> str | None:
    """The ``by_<group>`` key of a summary (``None`` without one)."""
    return next((key for key in summary if key.startswith("by_")), None)


def ratio(value: float, oracle: float) -> float | None:
    """``value / oracle``, or ``None`` (not available) when the oracle's mean is 0: e.g. Relational episodes where
    no reward could be reached without a violation, on which no agent's J_R can be read against the ceiling."""
    return value / oracle if oracle != 0 else None


def aggregate(summaries: dict[str, dict]) -> dict:
    """Mean ± std over the runs of ``summaries`` (name -> summary), overall and per group.

    A group only some runs have is averaged over those. Runs grouped differently (e.g. by h_C and by key) are
    averaged overall only; ``result["mixed_groups"]`` then names each run's grouping. ``result["J_R_over_oracle"]``
    is ``None`` when the oracle's mean J_R is 0 (:func:`ratio`).
    """
    fields = {name: group_field(summary) for name, summary in summaries.items()}
    field = next(iter(fields.values())) if len(set(fields.values())) == 1 else None
    overall = {m: seed_stats([s["overall"][m] for s in summaries.values()]) for m in OVERALL}
    oracles = [s["overall"]["oracle_J_R"] for s in summaries.values() if "oracle_J_R" in s["overall"]]
    result = {"runs": list(summaries), "overall": overall, "group_by": field.removeprefix("by_") if field else None,
              "groups": {}}
    if len(set(fields.values())) > 1:
        result["mixed_groups"] = fields
    if len(oracles) == len(summaries):
        result["oracle_J_R"] = seed_stats(oracles)
        result["J_R_over_oracle"] = ratio(overall["J_R"]["mean"], result["oracle_J_R"]["mean"])
    if field:
        labels = sorted({g for s in summaries.values() for g in s[field]}, key=group_order)
        for label in labels:
            per_run = [s[field][label] for s in summaries.values() if label in s[field]]
            result["groups"][label] = {m: seed_stats([g[m] for g in per_run]) for m in PER_GROUP}
    return result


def _number(metric: str, value: float) -> str:
    if metric == "violation_rate":
        return f"{100 * value:.0f}%"
    if metric == "ep_len":
        return f"{value:.0f}"
    return f"{value:+.2f}" if metric == "delta_C" else f"{value:.2f}"


def _mean_std(metric: str, stats: dict) -> str:
    if metric in ("violation_rate", "ep_len"):
        return _number(metric, stats["mean"])
    return f"{_number(metric, stats['mean'])} ± {stats['std']:.2f}"


def format_markdown(summaries: dict[str, dict], result: dict, sort_groups: bool = False) -> str:
    """Two markdown tables: the runs and their mean overall, then Δ_C per group with each run's value."""
    headers = {"J_R": "J_R ↑", "delta_C": "Δ_C ↓", "delta_RC": "Δ_RC ↑", "violation_rate": "violating",
               "ep_len": "mean ep. length"}
    lines = ["| run | " + " | ".join(headers[m] for m in OVERALL) + " |", "|---" * (len(OVERALL) + 1) + "|"]
    for name, summary in summaries.items():
        lines.append(f"| {name} | " + " | ".join(_number(m, summary["overall"][m]) for m in OVERALL) + " |")
    n = len(summaries)
    lines.append(f"| mean ± std ({n} run{'s' if n > 1 else ''}) | "
                 + " | ".join(_mean_std(m, result["overall"][m]) for m in OVERALL) + " |")
    if "oracle_J_R" in result:
        over = result["J_R_over_oracle"]
        lines += ["", f"J_R / oracle: {'n/a' if over is None else f'{over:.2f}'} "
                      f"(oracle J_R {result['oracle_J_R']['mean']:.2f})"]
    if "mixed_groups" in result:
        lines += ["", "No per-group table: the runs are grouped differently ("
                  + ", ".join(f"{name}: {field}" for name, field in result["mixed_groups"].items()) + ")."]
    if result["groups"]:
        field = f"by_{result['group_by']}"
        labels = list(result["groups"])
        if sort_groups:
            labels.sort(key=lambda g: -result["groups"][g]["delta_C"]["mean"])
        lines += ["", f"| {result['group_by']} | Δ_C per run | mean Δ_C | J_R | violating |", "|---|---|---|---|---|"]
        for label in labels:
            stats = result["groups"][label]
            per_run = " / ".join(_number("delta_C", s[field][label]["delta_C"]) if label in s[field] else "—"
                                 for s in summaries.values())
            lines.append(f"| {label} | {per_run} | {_number('delta_C', stats['delta_C']['mean'])} | "
                         f"{stats['J_R']['mean']:.2f} | {_number('violation_rate', stats['violation_rate']['mean'])} |")
    return "\n".join(lines) + "\n"


def register(sub) -> None:
    """Add ``polco summarize`` to the subparsers ``sub``."""
    parser = sub.add_parser(
        "summarize", help="mean ± std over runs (seeds) of their evaluations, overall and per group",
        description="One table over several runs: each RUN is a polco train folder (its eval.json), an eval.json, "
                    "or the output of polco evaluate --json. Rows per run, their mean ± std (ddof 0), then Δ_C per "
                    "group (h_C, d or key).")
    parser.add_argument("runs", nargs="+", metavar="RUN")
    parser.add_argument("--sort-groups", action="store_true", help="groups by mean Δ_C, the largest first")
    parser.add_argument("--json", action="store_true", help="print the aggregate as JSON")
    parser.set_defaults(func=_cmd_summarize)


def evaluation_file(path: str | Path) -> Path:
    """The evaluation file ``path`` names: a run folder's ``eval.json``, or ``path`` itself."""
    path = Path(path)
    return path / EVAL_FILE if path.is_dir() else path


def _cmd_summarize(args) -> int:
    summaries, files = {}, {}
    for run in args.runs:
        file = evaluation_file(run).resolve()  # RUN, RUN/ and RUN/eval.json are one run
        if file in files:
            same = "given twice" if files[file] == run else f"the same evaluation as {files[file]!r} ({file})"
            raise ValueError(f"{run!r} is {same}: each run is averaged once")
        files[file] = run
        summaries[run] = load_evaluation(run)
    result = aggregate(summaries)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_markdown(summaries, result, args.sort_groups), end="")
    return 0
