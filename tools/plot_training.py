"""Plot a training run's log.jsonl: the robot harness's contract figures per gait (nominal
grid, seed 0) against env steps, with the acceptance thresholds, and the training figures.

    .venv/bin/python tools/plot_training.py RUN_DIR [--out PNG]   (default RUN_DIR/progress.png)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from gaitpref.task.omega import GAITS  # noqa: E402

PANELS = (  # (figure, title, acceptance threshold, whether lower is better)
    ("worst_vel_err", "worst cell |velocity error| (m/s)", 0.05, True),
    ("worst_pitch_err", "worst cell |pitch error| (rad)", 0.05, True),
    ("worst_gait_match", "worst cell gait agreement", 0.85, False),
    ("worst_margin", "worst cell margin over the best other gait", 0.1, False),
    ("worst_yaw", "worst cell |yaw rate| (rad/s)", 0.03, True),
    ("falls", "falls on the grid (of 15 cells)", 0, True),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    lines = [json.loads(line) for line in (args.run / "log.jsonl").read_text().splitlines() if line.strip()]
    evals = [line for line in lines if f"contract/{GAITS[0]}/falls" in line]
    fig, axes = plt.subplots(2, 4, figsize=(16, 7))
    for ax, (key, title, threshold, _) in zip(axes.flat, PANELS):
        for gait in GAITS:
            ax.plot([e["steps"] / 1e6 for e in evals], [e[f"contract/{gait}/{key}"] for e in evals], "o-", label=gait)
        ax.axhline(threshold, color="k", ls="--", lw=0.8)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("env steps (M)")
    axes.flat[0].legend()
    steps = [line["steps"] / 1e6 for line in lines]
    for ax, key in zip(axes.flat[6:], ("student_mse", "falls_per_episode")):
        ax.plot(steps, [line.get(key, float("nan")) for line in lines], lw=0.8)
        ax.set_title(f"training: {key}", fontsize=9)
        ax.set_xlabel("env steps (M)")
    last = lines[-1]
    fig.suptitle(f"{args.run.name}: {last['steps'] / 1e6:.2f} M steps, {last['wall_s'] / 3600:.2f} h of training "
                 "(contract figures: robot harness, nominal, seed 0; dashed: acceptance)", fontsize=10)
    fig.tight_layout()
    out = args.out or args.run / "progress.png"
    fig.savefig(out, dpi=80)
    print(out)


if __name__ == "__main__":
    main()
