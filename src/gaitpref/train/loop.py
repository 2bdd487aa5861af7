"""The training loop both trainers (DAgger and PPO) run, with one run directory and one log
layout, as rsl-rl's OnPolicyRunner keeps its loop and logging in one place.

Each iteration the trainer's `iterate()` collects and updates (returning its figures, and how
long each phase took); the loop counts steps and training time, adds the environment's
episode figures, writes one JSON line to log.jsonl (iteration, steps, wall time, the clock,
the figures and, every `eval_interval` iterations, the contract's figures per gait in the
robot harness, `contract/<gait>/<figure>`), the same figures to TensorBoard (`tb/`, grouped
by `tensorboard_tag`), and the progress bar. Every `save_interval` iterations model_<iter>.pt
and latest.pt; at the end latest.pt (full training state, for --resume) and policy.pt (the
policy alone). A resumed run appends to the same log, first dropping lines past its
checkpoint.

Timing figures: collect_s and update_s (the two phases), steps_per_s over both.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

TRACKING = ("vel_err", "pitch_err", "gait_match", "falls_per_episode")


def tensorboard_tag(key: str) -> str:
    """A figure's TensorBoard tag: reward/<term> and contract/... as they are, the reward per
    step under train/, tracking errors under track/, losses under loss/, the rest under perf/."""
    if "/" in key:
        return key
    if key == "reward_per_step":
        return f"train/{key}"
    if key in TRACKING:
        return f"track/{key}"
    return f"{'loss' if key.startswith('loss') else 'perf'}/{key}"


class TrainingLoop:
    """Base of a trainer with `config` (a TrainConfig), `env` (a PupperTrainEnv), `out_dir`,
    `progress`, `iteration`, `steps`, `wall_s`; it implements `iterate()`, `save(path,
    with_state=True)`, `policy_net()` and `spaces`, and may refine `postfix` and the hooks."""

    out_dir: Path
    iteration: int
    steps: int
    wall_s: float
    # figures that may be NaN without the run having diverged
    may_be_nan: tuple[str, ...] = ()

    def iterate(self) -> tuple[dict[str, float], float, float]:
        """One iteration: (figures, collect seconds, update seconds)."""
        raise NotImplementedError

    def postfix(self, figures: dict[str, float]) -> str:
        return (f"rew {figures['reward_per_step']:+.2f} vel_err {figures['vel_err']:.3f} "
                f"pitch_err {figures['pitch_err']:.3f} gait {figures['gait_match']:.2f} "
                f"falls/ep {figures['falls_per_episode']:.2f}")

    def counted_figures(self) -> dict[str, float]:
        """Figures read once the iteration is counted (DAgger's lr: the next iteration's)."""
        return {}

    def before_learning(self) -> None:
        """Called once before the first iteration."""

    def after_learning(self) -> None:
        """Called once after the last iteration (also after an interruption)."""

    def learn(self, max_seconds: float | None = None) -> dict[str, float]:
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        cfg = self.config
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
        self.trim_log()
        writer = SummaryWriter(log_dir=str(self.out_dir / "tb"), flush_secs=30)
        bar = tqdm(total=cfg.total_steps, initial=min(self.steps, cfg.total_steps), unit="step",
                   unit_scale=True, disable=not self.progress, mininterval=2.0, dynamic_ncols=True)
        figures: dict[str, float] = {}
        start = time.perf_counter()
        try:
            self.before_learning()
            while self.steps < cfg.total_steps:
                figures = self._iteration()
                for key, value in figures.items():
                    writer.add_scalar(tensorboard_tag(key), value, self.steps)
                bar.update(min(cfg.steps_per_iteration, max(0, cfg.total_steps - bar.n)))
                bar.set_postfix_str(self.postfix(figures), refresh=False)
                self.save_if_due()
                if max_seconds is not None and time.perf_counter() - start > max_seconds:
                    break
        finally:
            self.after_learning()
            bar.close()
            self.save_final()
            writer.close()
        return figures

    def _iteration(self) -> dict[str, float]:
        figures, collect_s, update_s = self.iterate()
        n = self.config.steps_per_iteration
        self.steps += n
        self.iteration += 1
        self.wall_s += collect_s + update_s
        figures.update(self.env.stats.pop(n))
        figures.update(steps_per_s=n / (collect_s + update_s), collect_s=collect_s, update_s=update_s,
                       **self.counted_figures())
        bad = [k for k, v in figures.items() if not math.isfinite(v) and k not in self.may_be_nan]
        if bad:
            raise FloatingPointError(f"training diverged: {', '.join(bad)} not finite")
        return self.log_iteration(figures)

    # the run directory ------------------------------------------------------------------------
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
        # wall_s: training time (collect and update); time: the clock, so the harness's share shows too
        line = {"iteration": self.iteration, "steps": self.steps, "wall_s": round(self.wall_s, 2),
                "time": round(time.time(), 1), **figures}
        with open(self.out_dir / "log.jsonl", "a") as log:
            log.write(json.dumps(line, allow_nan=True) + "\n")
        return figures

    def save_final(self) -> None:
        self.save(self.out_dir / "latest.pt")
        self.save(self.out_dir / "policy.pt", with_state=False)
