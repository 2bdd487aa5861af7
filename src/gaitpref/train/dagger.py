"""DAgger: distil the gait controller into the clock-free, robot-format gait policy.

Each iteration, every robot takes `steps_per_iteration` control steps, each step driven by
the teacher with probability beta (or, with `mixing = "robot"`, a share beta of robots for
the whole iteration; beta decays linearly from beta_start to beta_end) (gaitpref.policies.controller, which sees the true state and its own clock),
the rest by the student (gaitpref.policies.pupper.PupperNet, which sees only the robot's
observation history). At every visited state the teacher's action, as the robot's action
u = (target - default) / 0.75, is the label; the student is fitted to all labels collected
so far (a buffer of the newest `buffer_size`) by mean squared error on u with Adam. The
student therefore learns from the states it reaches itself (Ross et al., 2011), including
the ones it drifts into.

The input normalisation is fixed after the first iteration (from its data).
Run directory as gaitpref.train.runner's: latest.pt, model_<iter>.pt, policy.pt,
config.json, tb/.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch

from gaitpref.errors import ConfigError
from gaitpref.policies.pupper import (PupperNet, load_pupper_checkpoint, net_from_checkpoint,
                                      save_pupper_checkpoint, training_state)
from gaitpref.train.checkpoints import RunCheckpoints
from gaitpref.train.config import TrainConfig
from gaitpref.train.env import PupperTrainEnv


class DaggerTrainer(RunCheckpoints):
    def __init__(self, config: TrainConfig, out_dir: Path, resume: Path | None = None,
                 progress: bool = True, command: str = ""):
        self.config = config.validate()
        self.out_dir = Path(out_dir)
        self.progress = progress
        self.command = command
        self.iteration = self.steps = 0
        self.wall_s = 0.0
        torch.manual_seed(config.seed)
        torch.set_num_threads(max(1, config.torch_threads))
        p = config.policy
        self.net = PupperNet(p.history, p.hidden, p.activation)
        self.normalised = False
        payload = None
        if resume is not None:
            payload = load_pupper_checkpoint(resume)
            training_state(payload, resume)
            self.net = net_from_checkpoint(payload)
            self.normalised = True
            self.iteration = int(payload["train"]["iteration"])
            self.steps = int(payload["train"]["steps"])
            self.wall_s = float(payload["train"]["wall_s"])
            self.command = " && ".join(c for c in (payload["meta"].get("train_command", ""), command) if c)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.dagger.learning_rate,
                                          weight_decay=config.dagger.weight_decay)
        if payload is not None and "optimizer" in payload["train"]:
            try:
                self.optimizer.load_state_dict(payload["train"]["optimizer"])
            except (KeyError, TypeError, ValueError, RuntimeError) as exc:
                raise ConfigError(f"checkpoint {str(resume)!r}: its optimizer state does not fit the network: "
                                  f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
        self.env = PupperTrainEnv(config, seed=config.seed + self.iteration)
        d = config.dagger
        self.inputs = np.zeros((d.buffer_size, self.net.input_dim), dtype=np.float32)
        self.labels = np.zeros((d.buffer_size, 12), dtype=np.float32)
        self.size = 0
        self.head = 0
        self._rng = np.random.default_rng(config.seed + 7)

    def beta(self) -> float:
        d = self.config.dagger
        frac = min(1.0, self.iteration / max(d.beta_decay_iterations, 1))
        return d.beta_start + (d.beta_end - d.beta_start) * frac

    # data -------------------------------------------------------------------------------------
    def _store(self, x: np.ndarray, y: np.ndarray) -> None:
        n, cap = len(x), len(self.inputs)
        idx = (self.head + np.arange(n)) % cap
        self.inputs[idx] = x
        self.labels[idx] = y
        self.head = (self.head + n) % cap
        self.size = min(self.size + n, cap)

    def collect(self) -> dict[str, float]:
        env, n = self.env, self.env.num_envs
        beta, per_step = self.beta(), self.config.dagger.mixing == "step"
        teacher_driven = self._rng.random(n) < beta
        disagreement = driven = 0.0
        steps = self.config.dagger.steps_per_iteration
        for _ in range(steps):
            if per_step:
                teacher_driven = self._rng.random(n) < beta
            driven += float(teacher_driven.mean())
            x = env.actor_input()
            label = env.targets_to_u(env.teacher_targets())
            with torch.no_grad():
                student = self.net(torch.from_numpy(x)).numpy().astype(np.float64)
            disagreement += float(np.mean((student - label) ** 2))
            self._store(x, label.astype(np.float32))
            env.step_u(np.where(teacher_driven[:, None], label, student))
        return {"beta": driven / steps, "student_mse": disagreement / steps}

    def _set_normalisation(self) -> None:
        data = torch.from_numpy(self.inputs[:self.size])
        with torch.no_grad():
            self.net.obs_mean.copy_(data.mean(dim=0))
            self.net.obs_std.copy_(data.std(dim=0))
        self.normalised = True

    def fit(self) -> float:
        d = self.config.dagger
        if not self.normalised:
            self._set_normalisation()
        self.net.train()
        batches = max(1, int(d.epochs * self.size / d.batch_size))
        total = 0.0
        for _ in range(batches):
            idx = self._rng.integers(0, self.size, d.batch_size)
            x = torch.from_numpy(self.inputs[idx])
            y = torch.from_numpy(self.labels[idx])
            loss = torch.mean((self.net(x) - y) ** 2)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            total += float(loss.detach())
        self.net.eval()
        return total / batches

    # checkpoints ------------------------------------------------------------------------------
    def meta(self) -> dict:
        return {"algorithm": "dagger", "train_steps": self.steps, "train_wall_s": round(self.wall_s, 1),
                "train_command": self.command, "teacher": "gaitpref.policies.controller.GaitController"}

    def save(self, path: Path, with_state: bool = True) -> None:
        state = None
        if with_state:
            state = {"iteration": self.iteration, "steps": self.steps, "wall_s": self.wall_s,
                     "config": self.config.to_dict(), "optimizer": self.optimizer.state_dict()}
        save_pupper_checkpoint(path, self.net, self.meta(), state)

    # loop -------------------------------------------------------------------------------------
    def learn(self, max_seconds: float | None = None) -> dict[str, float]:
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        cfg = self.config
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
        writer = SummaryWriter(log_dir=str(self.out_dir / "tb"), flush_secs=30)
        bar = tqdm(total=cfg.total_steps, initial=min(self.steps, cfg.total_steps), unit="step",
                   unit_scale=True, disable=not self.progress, mininterval=2.0, dynamic_ncols=True)
        figures: dict[str, float] = {}
        start = time.perf_counter()
        try:
            while self.steps < cfg.total_steps:
                t0 = time.perf_counter()
                figures = self.collect()
                t1 = time.perf_counter()
                figures["loss"] = self.fit()
                t2 = time.perf_counter()
                n = cfg.steps_per_iteration
                self.steps += n
                self.iteration += 1
                self.wall_s += t2 - t0
                figures.update(self.env.stats.pop(n))
                figures.update(steps_per_s=n / (t2 - t0), collect_s=t1 - t0, fit_s=t2 - t1)
                for k, v in figures.items():
                    writer.add_scalar(k if "/" in k else f"dagger/{k}", v, self.steps)
                bar.update(min(n, max(0, cfg.total_steps - bar.n)))
                bar.set_postfix_str(f"beta {figures['beta']:.2f} loss {figures['loss']:.4f} "
                                    f"student_mse {figures['student_mse']:.4f} vel_err {figures['vel_err']:.3f} "
                                    f"gait {figures['gait_match']:.2f} falls/ep {figures['falls_per_episode']:.2f}",
                                    refresh=False)
                self.save_if_due()
                if max_seconds is not None and time.perf_counter() - start > max_seconds:
                    break
        finally:
            bar.close()
            self.save_final()
            writer.close()
        return figures

    def close(self) -> None:
        self.env.close()
