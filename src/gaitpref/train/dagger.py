"""DAgger: distil the gait controller into the clock-free, robot-format gait policy.

Each iteration, every robot takes `steps_per_iteration` control steps, each step driven by
the teacher with probability beta (or, with `mixing = "robot"`, a share beta of robots for
the whole iteration; beta decays linearly from beta_start to beta_end) (gaitpref.policies.controller, which sees the true state and its own clock),
the rest by the student (gaitpref.policies.pupper.PupperNet, which sees only the robot's
observation history). At every visited state the teacher's action, as the robot's action u
in the gait's action space (gaitpref.policies.action_space), is the label; the student is
fitted to the labels aggregated so far (a reservoir sample of `buffer_size`) with Adam, its
learning rate decaying by a cosine to `learning_rate_end`. The loss is the Huber loss between
the net's pre-tanh output z and atanh(u): on u itself a saturated label (|u| near 1) has
almost no gradient (d tanh / dz = 1 - u^2). The student therefore learns from the states it
reaches itself (Ross et al., 2011), including the ones it drifts into.

Samples from the first `ramp_s` of an episode are not kept: the teacher ramps its command in
over that time since the reset, which no robot observation shows. The input normalisation is
set once, after `normalise_after_iterations` teacher-driven iterations, from their samples
(walking, not the start-up); fitting starts then. The buffer is not saved in checkpoints (it
holds gigabytes): a resumed run aggregates anew from the resumed student.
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
from gaitpref.policies.action_space import ACTION_SPACES, U_LIMIT
from gaitpref.policies.pupper import (PupperNet, action_spaces_from_checkpoint, load_pupper_checkpoint,
                                      net_from_checkpoint, save_pupper_checkpoint, training_state)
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
        # a resumed run keeps the action spaces its checkpoint was trained in
        self.spaces = action_spaces_from_checkpoint(payload) if payload is not None else ACTION_SPACES
        self.env = PupperTrainEnv(config, seed=config.seed + self.iteration, spaces=self.spaces)
        d = config.dagger
        self.inputs = np.zeros((d.buffer_size, self.net.input_dim), dtype=np.float32)
        self.labels = np.zeros((d.buffer_size, 12), dtype=np.float32)
        self.size = 0
        self.seen = 0
        self._rng = np.random.default_rng(config.seed + 7)
        from gaitpref.policies.controller import ControllerConfig

        self.ramp_s = ControllerConfig().ramp_s

    def beta(self) -> float:
        d = self.config.dagger
        frac = min(1.0, self.iteration / max(d.beta_decay_iterations, 1))
        return d.beta_start + (d.beta_end - d.beta_start) * frac

    # data -------------------------------------------------------------------------------------
    def _store(self, x: np.ndarray, y: np.ndarray) -> None:
        """Reservoir sampling (Vitter's algorithm R): the buffer stays a uniform sample of all
        samples seen. Sample k (0-based) fills a free slot, or replaces a random slot with
        chance cap / (k + 1)."""
        cap = len(self.inputs)
        k = self.seen + np.arange(len(x))
        slot = np.where(k < cap, k, self._rng.integers(0, np.maximum(k + 1, 1)))
        keep = slot < cap
        self.inputs[slot[keep]] = x[keep]
        self.labels[slot[keep]] = y[keep]
        self.seen += len(x)
        self.size = min(self.seen, cap)

    def collect(self) -> dict[str, float]:
        env, n = self.env, self.env.num_envs
        beta, per_step = self.beta(), self.config.dagger.mixing == "step"
        teacher_driven = self._rng.random(n) < beta
        disagreement = driven = 0.0
        steps = self.config.dagger.steps_per_iteration
        every = self.config.dagger.store_every
        for k in range(steps):
            if per_step:
                teacher_driven = self._rng.random(n) < beta
            driven += float(teacher_driven.mean())
            x = env.actor_input()
            label = env.targets_to_u(env.teacher_targets())
            with torch.no_grad():
                student = self.net(torch.from_numpy(x)).numpy().astype(np.float64)
            disagreement += float(np.mean((student - label) ** 2))
            if (self.iteration * steps + k) % every == 0:
                observable = env._obs["time"] >= self.ramp_s
                self._store(x[observable], label[observable].astype(np.float32))
            env.step_u(np.where(teacher_driven[:, None], label, student))
        return {"beta": driven / steps, "student_mse": disagreement / steps}

    def _set_normalisation(self) -> None:
        data = torch.from_numpy(self.inputs[:self.size])
        with torch.no_grad():
            self.net.obs_mean.copy_(data.mean(dim=0))
            self.net.obs_std.copy_(data.std(dim=0))
        self.normalised = True

    def learning_rate(self) -> float:
        d = self.config.dagger
        progress = min(1.0, self.iteration / max(self.config.iterations, 1))
        return d.learning_rate_end + (d.learning_rate - d.learning_rate_end) * 0.5 * (1.0 + np.cos(np.pi * progress))

    def fit(self) -> float:
        """One iteration's SGD on the aggregated buffer; the mean pre-tanh Huber loss (nan
        while the normalisation waits for walking data)."""
        d = self.config.dagger
        if self.size == 0 or (not self.normalised and self.iteration + 1 < d.normalise_after_iterations):
            return float("nan")
        if not self.normalised:
            self._set_normalisation()
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate()
        self.net.train()
        batches = max(1, int(d.epochs * self.size / d.batch_size))
        if d.max_batches:
            batches = min(batches, d.max_batches)
        total = 0.0
        for _ in range(batches):
            idx = self._rng.integers(0, self.size, d.batch_size)
            x = torch.from_numpy(self.inputs[idx])
            target = torch.atanh(torch.from_numpy(self.labels[idx]).clamp(-U_LIMIT, U_LIMIT))
            loss = torch.nn.functional.huber_loss(self.net.pre_tanh(x), target, delta=1.0)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            total += float(loss.detach())
        self.net.eval()
        return total / batches

    # checkpoints ------------------------------------------------------------------------------
    def policy_net(self) -> PupperNet:
        return self.net

    def meta(self) -> dict:
        return {"algorithm": "dagger", "train_steps": self.steps, "train_wall_s": round(self.wall_s, 1),
                "train_command": self.command, "teacher": "gaitpref.policies.controller.GaitController",
                "teacher_settings": self.config.dagger.teacher or "defaults"}

    def save(self, path: Path, with_state: bool = True) -> None:
        state = None
        if with_state:
            state = {"iteration": self.iteration, "steps": self.steps, "wall_s": self.wall_s,
                     "config": self.config.to_dict(), "optimizer": self.optimizer.state_dict()}
        save_pupper_checkpoint(path, self.net, self.meta(), state, self.spaces)

    # loop -------------------------------------------------------------------------------------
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
                figures.update(steps_per_s=n / (t2 - t0), collect_s=t1 - t0, fit_s=t2 - t1,
                               lr=self.learning_rate(), buffer=float(self.size))
                figures = self.log_iteration(figures)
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
