"""The run directory's checkpoint and log files, written the same way by both trainers (DAgger
and PPO): every `save_interval` iterations model_<iter>.pt and latest.pt; at the end latest.pt
(full training state, for --resume) and policy.pt (the policy alone). Every iteration one JSON
line in log.jsonl (iteration, steps, wall time, the trainer's figures) and, every
`eval_interval` iterations, the contract's figures per gait in the robot harness
(`contract/<gait>/<figure>`); a resumed run appends to the same log."""

from __future__ import annotations

import json
import time
from pathlib import Path


class RunCheckpoints:
    """Mixin for a trainer with `config.save_interval`, `iteration`, `out_dir` and
    `save(path, with_state=True)`."""

    out_dir: Path
    iteration: int

    def save_if_due(self) -> None:
        if self.iteration % self.config.save_interval == 0:
            self.save(self.out_dir / f"model_{self.iteration:05d}.pt")
            self.save(self.out_dir / "latest.pt")

    def trim_log(self) -> None:
        """Drop log lines past the checkpoint a run resumes from (written after it was saved),
        so a resumed run's log has each iteration once."""
        path = self.out_dir / "log.jsonl"
        if not path.is_file():
            return
        kept = [line for line in path.read_text().splitlines()
                if line.strip() and json.loads(line).get("iteration", 0) <= self.iteration]
        path.write_text("".join(line + "\n" for line in kept))

    def log_iteration(self, figures: dict[str, float]) -> dict[str, float]:
        """Append this iteration's line to log.jsonl (with the harness's contract figures when
        due); returns the figures, those included."""
        figures = dict(figures)
        interval = self.config.eval_interval
        if interval and self.iteration % interval == 0:
            from gaitpref.train.evaluate import harness_figures

            for gait, values in harness_figures(self.policy_net(), self.spaces).items():
                figures.update({f"contract/{gait}/{k}": float(v) for k, v in values.items()})
        # wall_s: training time (collect and fit); time: the clock, so the harness's share shows too
        line = {"iteration": self.iteration, "steps": self.steps, "wall_s": round(self.wall_s, 2),
                "time": round(time.time(), 1), **figures}
        with open(self.out_dir / "log.jsonl", "a") as log:
            log.write(json.dumps(line, allow_nan=True) + "\n")
        return figures

    def save_final(self) -> None:
        self.save(self.out_dir / "latest.pt")
        self.save(self.out_dir / "policy.pt", with_state=False)
