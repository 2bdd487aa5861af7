"""summary.md and mse.png from the study's results rows."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

PAPER_N4 = {"lgpl": 0.223, "pl": 0.455, "l2r": 0.821}  # MSE of omega to omega*, 4 queries
METRICS = (("mse_deployed", "deployed MSE"), ("mse_raw", "raw MSE (paper's metric)"),
           ("mse_vel_pitch", "velocity+pitch MSE"), ("gait_correct", "gait accuracy"),
           ("regret", "normalised regret"))


def aggregate(rows: list[dict], key: str, by=("method", "n")) -> dict[tuple, tuple[float, float, int]]:
    """Mean and std over seeds of the per-(task, method, n) means... over all rows grouped by `by`."""
    groups: dict[tuple, list[float]] = defaultdict(list)
    for row in rows:
        groups[tuple(_typed(k, row[k]) for k in by)].append(float(row[key]))
    return {k: (float(np.mean(v)), float(np.std(v)), len(v)) for k, v in groups.items()}


def _typed(key: str, value):
    return int(value) if key in ("n", "seed") else value


def headline(rows: list[dict], n: int = 4) -> dict[str, float]:
    agg = aggregate(rows, "mse_deployed")
    return {m: agg[(m, n)][0] for m in ("lgpl", "pl", "l2r") if (m, n) in agg}


def summary_markdown(rows: list[dict], methods, n_values, tasks, title: str) -> str:
    lines = [f"# {title}", "", f"{len(rows)} cells: {len(tasks)} tasks x {len(methods)} methods x "
             f"n in {list(n_values)} x seeds. Each entry is mean +- std over tasks and seeds.", ""]
    for key, label in METRICS:
        agg = aggregate(rows, key)
        lines += [f"## {label}, all tasks", "", "| method | " + " | ".join(f"n = {n}" for n in n_values) + " |",
                  "|---|" + "---|" * len(n_values)]
        for m in methods:
            cells = [f"{agg[(m, n)][0]:.3f} +- {agg[(m, n)][1]:.3f}" if (m, n) in agg else "-" for n in n_values]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Against the paper at n = 4", "",
              "| ratio | paper (raw MSE) | ours, raw MSE | ours, deployed MSE |", "|---|---|---|---|"]
    raw, dep = aggregate(rows, "mse_raw"), aggregate(rows, "mse_deployed")
    for other in ("pl", "l2r"):
        if ("lgpl", 4) in raw and (other, 4) in raw:
            paper = PAPER_N4["lgpl"] / PAPER_N4[other]
            ours_raw = raw[("lgpl", 4)][0] / max(raw[(other, 4)][0], 1e-12)
            ours_dep = dep[("lgpl", 4)][0] / max(dep[(other, 4)][0], 1e-12)
            lines.append(f"| LGPL / {other.upper()} | {paper:.2f} | {ours_raw:.2f} | {ours_dep:.2f} |")
    lines.append("")
    per_task = aggregate(rows, "mse_deployed", by=("task", "method", "n"))
    lines += ["## Deployed MSE per task", ""]
    for task in tasks:
        lines += [f"### {task}", "", "| method | " + " | ".join(f"n = {n}" for n in n_values) + " |",
                  "|---|" + "---|" * len(n_values)]
        for m in methods:
            cells = [f"{per_task[(task, m, n)][0]:.3f} +- {per_task[(task, m, n)][1]:.3f}"
                     if (task, m, n) in per_task else "-" for n in n_values]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def plot_mse(rows: list[dict], methods, n_values, tasks, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = ["all tasks"] + list(tasks)
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 3.2), sharey=True)
    for ax, panel in zip(np.atleast_1d(axes), panels):
        subset = rows if panel == "all tasks" else [r for r in rows if r["task"] == panel]
        agg = aggregate(subset, "mse_deployed")
        for m in methods:
            ns = [n for n in n_values if (m, n) in agg]
            if not ns:
                continue
            mean = np.array([agg[(m, n)][0] for n in ns])
            std = np.array([agg[(m, n)][1] for n in ns])
            ax.plot(ns, mean, marker="o", label=m)
            ax.fill_between(ns, np.maximum(mean - std, 0), mean + std, alpha=0.12)
        ax.set_title(panel)
        ax.set_xlabel("ranked trajectories")
        ax.set_xticks(list(n_values))
    np.atleast_1d(axes)[0].set_ylabel("MSE of deployed omega to omega*")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
