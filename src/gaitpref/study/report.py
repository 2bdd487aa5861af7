"""summary.md and mse.png from the study's results rows.

Every table entry is a mean +- std over seeds of the per-seed mean over tasks: the spread
says how much the figure moves with the draw of candidates and oracle noise, not how much
tasks differ from one another (the per-task tables show that).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

PAPER_N4 = {"lgpl": 0.223, "pl": 0.455, "l2r": 0.821}  # MSE of omega to omega*, 4 queries
METRICS = (("mse_deployed", "deployed MSE"), ("mse_raw", "raw MSE (paper's metric)"),
           ("mse_vel_pitch", "velocity+pitch MSE"), ("gait_correct", "gait accuracy"),
           ("p_true_gait", "P(true gait | ranking), learned methods"),
           ("regret", "normalised regret"))


def _typed(key: str, value):
    return int(value) if key in ("n", "seed") else value


def aggregate(rows: list[dict], key: str, by=("method", "n")) -> dict[tuple, tuple[float, float, int]]:
    """(mean, std, seeds) over seeds of the per-seed mean of `key` over the other rows of
    each `by` group (tasks, for the default grouping). Rows without the key are left out."""
    per_seed: dict[tuple, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for row in rows:
        value = row.get(key)
        if value in (None, ""):
            continue
        per_seed[tuple(_typed(k, row[k]) for k in by)][int(row["seed"])].append(float(value))
    out = {}
    for group, seeds in per_seed.items():
        means = [float(np.mean(v)) for v in seeds.values()]
        out[group] = (float(np.mean(means)), float(np.std(means)), len(means))
    return out


def headline(rows: list[dict], n: int = 4) -> dict[str, float]:
    agg = aggregate(rows, "mse_deployed")
    return {m: agg[(m, n)][0] for m in ("lgpl", "lgpl-refine", "pl", "l2r", "top1") if (m, n) in agg}


def _cell(agg, key, digits=3) -> str:
    if key not in agg:
        return "-"
    mean, std, _ = agg[key]
    return f"{mean:.{digits}f} +- {std:.{digits}f}"


def acceptance_lines(rows: list[dict], n_values) -> list[str]:
    """Issue 14's acceptance figures, from whatever methods and n the rows hold."""
    dep, gait = aggregate(rows, "mse_deployed"), aggregate(rows, "gait_correct")

    def ratio(a, b, n):
        if (a, n) in dep and (b, n) in dep:
            return dep[(a, n)][0] / max(dep[(b, n)][0], 1e-12)
        return None

    out = ["| figure | value | target |", "|---|---|---|"]
    for n in n_values:
        r = ratio("lgpl", "top1", n)
        if r is not None:
            out.append(f"| n = {n}: LGPL / top-1, deployed MSE | {r:.2f} | <= 0.70 |")
    if 4 in n_values:
        for other, target in (("l2r", "<= 0.70"), ("pl", "<= 0.50")):
            r = ratio("lgpl", other, 4)
            if r is not None:
                out.append(f"| n = 4: LGPL / {other.upper()}, deployed MSE | {r:.2f} | {target} |")
        if ("lgpl", 4) in gait and ("top1", 4) in gait:
            out.append(f"| n = 4: gait accuracy LGPL vs top-1 | {gait[('lgpl', 4)][0]:.3f} vs "
                       f"{gait[('top1', 4)][0]:.3f} | LGPL >= top-1 |")
    for n in n_values:
        if ("lgpl-refine", n) in dep and ("lgpl", n) in dep:
            out.append(f"| n = {n}: lgpl-refine ({n // 2} + {n - n // 2}) / one-shot LGPL | "
                       f"{ratio('lgpl-refine', 'lgpl', n):.2f} | < 1 |")
    return out + [""]


def summary_markdown(rows: list[dict], methods, n_values, tasks, title: str) -> str:
    seeds = len({int(r["seed"]) for r in rows})
    lines = [f"# {title}", "", f"{len(rows)} cells: {len(tasks)} tasks x {len(methods)} methods x "
             f"n in {list(n_values)} x {seeds} seeds. Each entry: mean +- std over seeds of the "
             "mean over tasks.", ""]
    lines += ["## Acceptance (issue 14)", ""] + acceptance_lines(rows, n_values)
    for key, label in METRICS:
        agg = aggregate(rows, key)
        lines += [f"## {label}, all tasks", "", "| method | " + " | ".join(f"n = {n}" for n in n_values) + " |",
                  "|---|" + "---|" * len(n_values)]
        for m in methods:
            if not any((m, n) in agg for n in n_values):
                continue
            lines.append(f"| {m} | " + " | ".join(_cell(agg, (m, n)) for n in n_values) + " |")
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
    lines += ["## Deployed MSE per task (mean +- std over seeds)", ""]
    for task in tasks:
        lines += [f"### {task}", "", "| method | " + " | ".join(f"n = {n}" for n in n_values) + " |",
                  "|---|" + "---|" * len(n_values)]
        for m in methods:
            lines.append(f"| {m} | " + " | ".join(_cell(per_task, (task, m, n)) for n in n_values) + " |")
        lines.append("")
    return "\n".join(lines)


def plot_mse(rows: list[dict], methods, n_values, tasks, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = ["all tasks"] + list(tasks)
    cols = min(len(panels), 7)
    rows_n = int(np.ceil(len(panels) / cols))
    fig, axes = plt.subplots(rows_n, cols, figsize=(3.0 * cols, 2.8 * rows_n), sharey=True,
                             squeeze=False)
    for ax, panel in zip(axes.flat, panels):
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
        ax.set_title(panel, fontsize=9)
        ax.set_xticks(list(n_values))
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("ranked trajectories")
    axes[0, 0].set_ylabel("MSE of deployed omega to omega*")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
