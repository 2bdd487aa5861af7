"""The run directory's checkpoint files, written the same way by both trainers (DAgger and
PPO): every `save_interval` iterations model_<iter>.pt and latest.pt; at the end latest.pt
(full training state, for --resume) and policy.pt (the policy alone)."""

from __future__ import annotations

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

    def save_final(self) -> None:
        self.save(self.out_dir / "latest.pt")
        self.save(self.out_dir / "policy.pt", with_state=False)
