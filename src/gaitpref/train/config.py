"""The typed training configuration, read from TOML (`gaitpref train --config FILE`).

Every field has a default; a TOML file sets any subset, in sections that mirror the
dataclasses (`[env]`, `[ppo]`, `[policy]`) plus top-level keys. Unknown keys are errors."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gaitpref.config import build
from gaitpref.errors import ConfigError
from gaitpref.files import load_toml
from gaitpref.robot import model as robot_model
from gaitpref.sim.vec_env import Randomisation


@dataclass(frozen=True)
class EnvSettings:
    episode_seconds: float = 10.0
    # the policy's tick: the robot's own 52 Hz (5 physics steps of 1/260 s), not the 50 Hz of
    # the robot's training: a clock-free policy counts its rhythm in ticks, so one trained at
    # 50 Hz ran 4 % fast on the robot's loop (pace's rate 0.952 of the pattern's at 50 Hz, 0.990 at 52)
    control_dt: float = robot_model.ROBOT_POLICY_DT
    substeps: int = 5
    # the robot's motor board clamps every target 0.1 rad inside the joint ranges, which the
    # harness models and the gait controller's settled knee targets reach (its pace at -0.5
    # m/s, nose up, fell 0.04 short of its speed tolerance with them): train where it runs
    board_limits: bool = True
    omega_resample_s: float = 4.0  # mean time between mid-episode omega changes (0: never)
    command_rate: tuple[float, float] = (0.5, 0.3)  # m/s and rad per second a mid-episode change moves at
    grid_fraction: float = 0.5  # share of omegas drawn from the grid values, the rest uniform
    push_interval_s: float = 3.0  # 0 disables pushes
    push_speed: float = 0.3
    # gait draw odds (trot, pace, bound)
    gait_odds: tuple[float, float, float] = (1.0, 1.0, 1.0)
    # per robot and episode, TOML section [env.randomisation]; defaults: the robot's training
    # ranges (pupper-v3.md section 6) where our env has them, whole-robot mass, but what the
    # teacher cannot walk through (teacher-driven, 128 robots, 15 s with pushes): action
    # latency up to a whole control step (20 ms) made the bound fall in 13 of 44 episodes,
    # 4 ms in 3 of 38; kp down to 0.8 x made the trot fall in 4 of 31
    randomisation: Randomisation = field(default_factory=lambda: Randomisation(
        friction_range=(0.6, 1.4), mass_range=(0.9, 1.2), com_shift=0.02, kp_range=(0.9, 1.1),
        kd_range=(0.8, 1.4), max_latency_s=0.004))
    obs_noise: float = 1.0  # x the robot's training observation noise (0: none)
    imu_latency_p: float = 0.5  # chance that the IMU reading is one step old (per `latency_draw`)
    # chance at each control step that the motors get the previous step's targets: the robot's
    # training draws a one-tick action delay with p = 0.8 at every tick (pupper-v3.md section
    # 6) and the harness, and so the acceptance, runs it so; 0: only randomisation.max_latency_s
    action_latency_p: float = 0.0
    # "episode": one IMU-latency draw per episode; "step": a draw at every control step, the
    # robot's way (and the harness's), with action_latency_p drawn per step alike
    latency_draw: str = "episode"
    fall_penalty: float = 10.0  # subtracted from the reward at a fall
    velocity_bonus: float = 0.0  # + this x exp(-(v - omega_v)^2 / sigma^2): sharper velocity shaping
    velocity_bonus_sigma: float = 0.1  # m/s
    # the contract's pitch and heading-drift thresholds (0.05 rad, 0.03 rad/s) sit where r_omega's
    # quadratic terms are almost flat (0.03 rad/s of drift costs 0.014 a step): these give them a slope
    pitch_bonus: float = 0.0  # + this x exp(-(theta - omega_pitch)^2 / sigma^2)
    pitch_bonus_sigma: float = 0.05  # rad
    heading_bonus: float = 0.0  # + this x exp(-psi_err^2 / sigma^2), psi_err the reward's heading error
    heading_bonus_sigma: float = 0.1  # rad: a steady drift d sits 2 s x d off the reference
    gait_bonus: float = 0.0  # + this x the commanded gait's agreement over the best other's (this step's, at the run's best shift)
    reward_scale: float = 0.1


@dataclass(frozen=True)
class PPOSettings:
    num_steps_per_env: int = 24
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.002
    learning_rate: float = 5e-4
    max_grad_norm: float = 1.0
    schedule: str = "adaptive"
    desired_kl: float = 0.01
    critic_warmup_iterations: int = 0  # first iterations update the critic alone (actor from DAgger)
    # a pull toward the policy this PPO stage started from (the DAgger student), so that PPO
    # improves on it without forgetting its gaits: after each update, `anchor_batches` Adam
    # steps on Huber(actor's pre-tanh mean, the start's) over the iteration's states, at
    # anchor_coef x PPO's learning rate (Adam's steps do not scale with a loss's weight, so the
    # coefficient scales the step), falling linearly to 0 over `anchor_decay_iterations`
    anchor_coef: float = 0.0
    anchor_decay_iterations: int = 1000
    anchor_batches: int = 4


@dataclass(frozen=True)
class DaggerSettings:
    """Distillation of the gait controller (the teacher) into the clock-free robot-format
    policy: each iteration `steps_per_iteration` control steps of every robot are collected
    with a `beta` share of robots driven by the teacher (the rest by the student), the
    teacher's actions are the labels, and the student is fitted to the aggregated data."""

    steps_per_iteration: int = 50
    # "step": at every step each robot is driven by the teacher with probability beta, which
    # keeps the gait's rhythm locked to the teacher's clock (the student has none: a student
    # left to drive drifts in phase and the teacher's labels stop agreeing with its history);
    # "robot": a beta share of robots is driven by the teacher for the whole iteration
    mixing: str = "step"
    beta_start: float = 1.0  # chance / share of the teacher driving, decaying linearly
    beta_end: float = 0.0
    beta_decay_iterations: int = 40
    # samples kept: once full, each new sample replaces a random one with the chance that
    # keeps the buffer a uniform sample of everything collected (reservoir sampling), so the
    # aggregate spans the whole run, not its newest iterations
    buffer_size: int = 400_000
    store_every: int = 1  # keep every k-th control step's samples (consecutive steps are near copies)
    epochs: float = 1.0  # passes over the buffer's size in samples, per iteration
    max_batches: int = 0  # at most this many batches an iteration (0: no cap): SGD on a full buffer outgrew collecting
    batch_size: int = 2048
    learning_rate: float = 1e-3
    learning_rate_end: float = 1e-4  # cosine decay to this over the run's iterations
    weight_decay: float = 0.0
    # iterations collected (teacher-driven at beta_start = 1) before the input normalisation is
    # set from their settled samples and fitting starts: the start-up second alone gives
    # spreads 1.1-1.8x narrower than walking does
    normalise_after_iterations: int = 4
    # the gait controller's settings for the teacher: "" its defaults, or the name of a file
    # of ControllerConfig overrides in gaitpref/train/teachers/ (`teacher_config`), e.g.
    # "robot_latency": tuned to hold its gaits through the robot's one-tick action delay
    teacher: str = ""


@dataclass(frozen=True)
class PolicySettings:
    history: int = 4  # robot frames the policy sees, newest first
    hidden: tuple[int, ...] = (256, 128, 128)
    critic_hidden: tuple[int, ...] = (256, 128, 128)
    activation: str = "elu"
    init_std: float = 0.3  # PPO's initial action noise, in pre-tanh units


ALGORITHMS = ("dagger", "ppo")


@dataclass(frozen=True)
class TrainConfig:
    algorithm: str = "dagger"  # "dagger": distil the gait controller; "ppo": improve on the reward
    total_steps: int = 5_000_000  # env steps (robots x control steps)
    num_envs: int = 256
    seed: int = 0
    save_interval: int = 50  # iterations between checkpoints
    # iterations between the contract's figures in the robot harness (nominal, seed 0, each
    # gait's envelope grid), written to the run's log.jsonl; 0: never
    eval_interval: int = 0
    torch_threads: int = 1
    env: EnvSettings = field(default_factory=EnvSettings)
    ppo: PPOSettings = field(default_factory=PPOSettings)
    dagger: DaggerSettings = field(default_factory=DaggerSettings)
    policy: PolicySettings = field(default_factory=PolicySettings)

    @property
    def steps_per_iteration(self) -> int:
        per_env = self.dagger.steps_per_iteration if self.algorithm == "dagger" else self.ppo.num_steps_per_env
        return self.num_envs * per_env

    @property
    def iterations(self) -> int:
        return max(1, -(-self.total_steps // self.steps_per_iteration))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config") -> "TrainConfig":
        return build(cls(), data, source)

    @classmethod
    def from_toml(cls, path: Path | str) -> "TrainConfig":
        return cls.from_dict(load_toml(path, "config file"), str(path))

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def validate(self) -> "TrainConfig":
        """Every value checked before any training, so that a run cannot fail (or divide by
        zero at its first checkpoint) only after it trained."""
        _check_numbers(self, "")
        if self.algorithm not in ALGORITHMS:
            raise ConfigError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}")
        if self.num_envs < 1:
            raise ConfigError(f"num_envs must be >= 1, got {self.num_envs}")
        if self.total_steps < 1:
            raise ConfigError(f"total_steps must be >= 1, got {self.total_steps}")
        if self.save_interval < 1 or self.eval_interval < 0:
            raise ConfigError("save_interval must be >= 1 and eval_interval >= 0")
        if self.ppo.num_mini_batches < 1 or (self.num_envs * self.ppo.num_steps_per_env) % self.ppo.num_mini_batches:
            raise ConfigError("num_envs x num_steps_per_env must divide into num_mini_batches")
        if self.ppo.anchor_coef < 0 or self.ppo.anchor_decay_iterations < 1 or self.ppo.anchor_batches < 1:
            raise ConfigError("ppo: anchor_coef must be >= 0, anchor_decay_iterations and anchor_batches >= 1")
        self.env.randomisation.validate("env.randomisation")
        odds = self.env.gait_odds
        if len(odds) != 3 or min(odds) < 0 or sum(odds) <= 0:
            raise ConfigError(f"gait_odds must be three non-negative numbers, not all 0, got {list(odds)}")
        if self.policy.history < 1:
            raise ConfigError(f"policy.history must be >= 1, got {self.policy.history}")
        for name in ("imu_latency_p", "action_latency_p"):
            if not 0 <= getattr(self.env, name) <= 1:
                raise ConfigError(f"env.{name} must be in [0, 1], got {getattr(self.env, name)}")
        for name in ("velocity_bonus_sigma", "pitch_bonus_sigma", "heading_bonus_sigma"):
            if not getattr(self.env, name) > 0:
                raise ConfigError(f"env.{name} must be > 0, got {getattr(self.env, name)}")
        if self.env.latency_draw not in ("episode", "step"):
            raise ConfigError(f"env.latency_draw must be episode or step, got {self.env.latency_draw!r}")
        d = self.dagger
        if not (0 <= d.beta_end <= 1 and 0 <= d.beta_start <= 1) or d.buffer_size < d.batch_size:
            raise ConfigError("dagger: betas must be in [0, 1] and buffer_size >= batch_size")
        if d.mixing not in ("step", "robot"):
            raise ConfigError(f"dagger.mixing must be step or robot, got {d.mixing!r}")
        if d.store_every < 1 or d.normalise_after_iterations < 0:
            raise ConfigError("dagger: store_every must be >= 1 and normalise_after_iterations >= 0")
        teacher_config(d.teacher)  # an unknown teacher is refused before any training
        if not 0 < d.learning_rate_end <= d.learning_rate:
            raise ConfigError(f"dagger: learning_rate_end must be in (0, learning_rate], got {d.learning_rate_end}")
        return self


# counts that must be at least 1 (a 0 divides by zero or loops forever once training runs)
_POSITIVE = {"total_steps", "num_envs", "save_interval", "torch_threads", "num_steps_per_env",
             "num_learning_epochs", "num_mini_batches", "steps_per_iteration", "buffer_size",
             "batch_size", "history"}


def _check_numbers(config, where: str) -> None:
    """No NaN or infinity anywhere in the config, counts positive, sizes and rates > 0."""
    for f in dataclasses.fields(config):
        value, key = getattr(config, f.name), f"{where}{f.name}"
        if dataclasses.is_dataclass(value):
            _check_numbers(value, key + ".")
            continue
        items = value if isinstance(value, tuple) else (value,)
        if any(isinstance(v, float) and not math.isfinite(v) for v in items):
            raise ConfigError(f"config key {key!r} must be finite, got {value!r}")
        if f.name in _POSITIVE and not all(isinstance(v, int) and v >= 1 for v in items):
            raise ConfigError(f"config key {key!r} must be at least 1, got {value!r}")
        if (f.name in ("hidden", "critic_hidden") and not (value and all(isinstance(v, int) and v >= 1
                                                                          for v in value))):
            raise ConfigError(f"config key {key!r} must be positive layer sizes, got {list(value)}")
        if f.name in ("learning_rate", "init_std", "epochs", "reward_scale") and not value > 0:
            raise ConfigError(f"config key {key!r} must be positive, got {value!r}")
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value < 0:
            raise ConfigError(f"config key {key!r} must not be negative, got {value!r}")


TEACHERS_DIR = Path(__file__).with_name("teachers")


def teacher_names() -> list[str]:
    return sorted(p.stem for p in TEACHERS_DIR.glob("*.json"))


def teacher_config(name: str):
    """The gait controller's settings for the DAgger teacher `name` ("": the defaults): its
    file's ControllerConfig overrides (each a number or a (trot, pace, bound) list)."""
    import json

    from gaitpref.policies.controller import ControllerConfig

    if not name:
        return ControllerConfig()
    if name not in teacher_names():
        raise ConfigError(f"dagger.teacher {name!r} unknown; expected one of {', '.join(teacher_names())} or \"\"")
    overrides = json.loads((TEACHERS_DIR / f"{name}.json").read_text())
    fields = {f.name for f in dataclasses.fields(ControllerConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ConfigError(f"teacher {name!r}: unknown controller setting {unknown[0]!r}")
    return dataclasses.replace(ControllerConfig(), **{k: tuple(v) if isinstance(v, list) else v
                                                      for k, v in overrides.items()})
