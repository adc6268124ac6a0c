"""``OUT/<table>/results.json`` and ``results.md``: every job's record, and the table as the paper prints it.

Rows are methods, columns the table's metrics over all episodes and per group (h_C, d, key or kind), each
the mean ± std over the seeds that finished (population std, ddof 0), then the env steps and the mean wall
time per run.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sb3_polco.reproduce.execute import EVAL_FILE, JOB_FILE, write_json
from sb3_polco.reproduce.jobs import Job
from sb3_polco.reproduce.tables import Table

HEADERS = {"J_R": "J_R ↑", "delta_C": "Δ_C ↓", "delta_RC": "Δ_RC ↑", "acc": "ACC ↑", "auc": "AUC ↑", "mse": "MSE ↓"}


def job_record(out: Path, job: Job, status: str, error: str | None = None) -> dict:
    """What results.json says about one job, read from its folder (the same for a job run now or earlier).

    :param out: the results root
    :param job: the job
    :param status: "ran", "evaluated" (only the table's own evaluation ran now), "read back" or "failed"
    :param error: the failure's traceback
    """
    record = {"name": job.name, "folder": job.folder, "method": job.method.name, "slug": job.method.slug,
              "seed": job.seed, "status": status}
    folder = out / job.folder
    if status == "failed":
        return {**record, "error": error}
    base = json.loads((folder / EVAL_FILE).read_text())
    summary = json.loads((folder / job.evaluation_file).read_text()) if job.evaluation_file else base
    info = json.loads((folder / JOB_FILE).read_text()) if (folder / JOB_FILE).is_file() else {}
    timings = dict(base.get("timings", {}))
    if job.evaluation_file:
        timings["table_eval_s"] = summary.get("timings", {}).get("eval_s", 0.0)
    return {
        **record,
        "summary": {k: v for k, v in summary.items() if k == "overall" or k.startswith("by_")},
        "settings": base.get("settings", job.settings),
        "evaluation": summary.get("settings") if job.evaluation_file else None,
        "timesteps": base.get("timesteps"),
        "timings": timings,
        "wall_s": info.get("wall_s", sum(timings.values())),
        "machine": info.get("machine"),
    }


def seed_stats(values: list[float]) -> dict:
    """Mean, population std (ddof 0), count and the values themselves."""
    array = np.asarray(values, dtype=float)
    return {"mean": float(array.mean()), "std": float(array.std()), "n": len(values), "values": list(map(float, values))}


def group_order(label: str):
    """Sort key of group labels: numbers (h_C, d) in numeric order, then names (keys) alphabetically."""
    return (0, int(label), "") if label.lstrip("-").isdigit() else (1, 0, label)


def aggregate(table: Table, records: list[dict]) -> list[dict]:
    """Per method of the records (in table order): mean ± std over seeds, overall and per group."""
    rows = []
    for method in table.methods:
        done = [r for r in records if r["slug"] == method.slug and "summary" in r]
        if not any(r["slug"] == method.slug for r in records):
            continue
        summaries = [r["summary"] for r in done]
        groups = sorted({g for s in summaries for g in s.get(f"by_{table.group_by}", {})}, key=group_order)
        row = {"name": method.name, "slug": method.slug, "seeds": [r["seed"] for r in done],
               "failed_seeds": [r["seed"] for r in records if r["slug"] == method.slug and r["status"] == "failed"],
               "overall": {}, "groups": {}}
        if table.show_overall and summaries:
            row["overall"] = {m: seed_stats([s["overall"][m] for s in summaries]) for m in table.metrics}
        for group in groups:
            per_seed = [s[f"by_{table.group_by}"][group] for s in summaries if group in s[f"by_{table.group_by}"]]
            row["groups"][group] = {m: seed_stats([g[m] for g in per_seed]) for m in table.metrics}
        steps = [r["timesteps"] for r in done if r.get("timesteps")]
        row["timesteps"] = float(np.mean(steps)) if steps else None
        row["wall_s"] = float(np.mean([r["wall_s"] for r in done])) if done else None
        rows.append(row)
    return rows


def _cell(stats: dict | None, metric: str) -> str:
    if not stats:
        return "—"
    digits = 3 if metric in ("acc", "auc", "mse") else 2
    sign = "+" if metric == "delta_C" else ""
    return f"{stats['mean']:{sign}.{digits}f} ± {stats['std']:.{digits}f}"


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "—"
    if seconds < 120:
        return f"{seconds:.1f} s"
    return f"{seconds / 60:.1f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


def _where(table: Table) -> str:
    from sb3_polco.envs.registration import ENV_KINDS

    if table.kinds:
        return f"test split of {', '.join(table.kinds)}"
    trained = table.env + "".join(f", {k}={v}" for k, v in table.env_kwargs.items())
    if not table.eval_kind:
        return trained
    evaluated = next(env for env, kind in ENV_KINDS.items() if kind == table.eval_kind)
    return f"trained on {trained}; evaluated on {evaluated}"


def format_markdown(table: Table, results: dict) -> str:
    """The markdown of ``results`` (the dict written to results.json)."""
    rows = results["methods"]
    groups = sorted({g for row in rows for g in row["groups"]}, key=group_order)
    header = ["method", "seeds"]
    if table.show_overall:
        header += [HEADERS[m] for m in table.metrics]
    header += [f"{HEADERS[m]} {table.group_label}={g}" for g in groups for m in table.metrics]
    header += ["env steps per run", "wall time per run"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [row["name"], str(len(row["seeds"])) + (f" ({len(row['failed_seeds'])} failed)" if row["failed_seeds"]
                                                        else "")]
        if table.show_overall:
            cells += [_cell(row["overall"].get(m), m) for m in table.metrics]
        cells += [_cell(row["groups"].get(g, {}).get(m), m) for g in groups for m in table.metrics]
        cells += [f"{row['timesteps']:,.0f}" if row["timesteps"] else "—", _duration(row["wall_s"])]
        lines.append("| " + " | ".join(cells) + " |")

    options, driver = results["options"], results["driver"]
    hosts = sorted({r["machine"]["host"] for r in results["jobs"] if r.get("machine")})
    counts = ", ".join(f"{n} {status}" for status, n in results["counts"].items() if n)
    text = [
        f"# {table.name}: {table.paper} — {table.title}",
        "",
        f"{_where(table)}; seeds {', '.join(map(str, options['seeds']))}; {options['eval_episodes']:,} test-split "
        f"{'constraint-map pairs per kind' if table.kinds else 'episodes'} per run; mean ± std over seeds (ddof 0). "
        f"Texts: {options['data_dir'] or 'synthetic'}.",
        "",
        *lines,
        "",
    ]
    for kind, info in results["interpreters"].items():
        v = info.get("validation") or {}
        val = f"; validation acc {v['acc']:.3f}, auc {v['auc']:.3f}, mse {v['mse']:.3f}" if v else ""
        encoder = (info["settings"].get("config") or {}).get("text_encoder", "default")
        encoder = "" if encoder == "default" else f", text encoder {encoder}"
        if info.get("members", 1) > 1:
            encoder += f", {info['members']}-member ensemble"
        text.append(f"Stage 1 ({kind}): {info['path']}, {info['settings'].get('trajectories')} trajectories"
                    f"{encoder}, pre-trained in {_duration(info.get('total_time_s'))}{val}.")
    text += [
        f"Machine: {driver.get('cpu') or driver['processor']}, {driver['platform']}, {driver['cpu_count']} CPUs "
        f"(os.cpu_count()) on "
        f"{driver['host']}; backend: {results['backend']}; jobs ran on: {', '.join(hosts) or '—'}.",
        f"This invocation: {counts}; wall time {_duration(results['wall_s'])}.",
    ]
    if table.notes:
        text += ["", table.notes]
    return "\n".join(text) + "\n"


def write_results(out: Path, table: Table, results: dict) -> Path:
    """Write ``results.json`` and ``results.md`` into ``OUT/<table>`` (atomically); returns the JSON path."""
    from sb3_polco.utils import atomic_write_bytes

    folder = out / table.name
    write_json(folder / "results.json", results)
    atomic_write_bytes(folder / "results.md", format_markdown(table, results).encode())
    return folder / "results.json"
