"""The typed training configuration, read from TOML (`gaitpref train --config FILE`).

Every field has a default; a TOML file sets any subset, in sections that mirror the
dataclasses (`[env]`, `[ppo]`, `[policy]`) plus top-level keys. Unknown keys are errors."""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gaitpref.errors import ConfigError
from gaitpref.sim.vec_env import Randomisation


@dataclass(frozen=True)
class EnvSettings:
    episode_seconds: float = 10.0
    omega_resample_s: float = 4.0  # mean time between mid-episode omega changes (0: never)
    grid_fraction: float = 0.5  # share of omegas drawn from the grid values, the rest uniform
    push_interval_s: float = 3.0  # 0 disables pushes
    push_speed: float = 0.3
    # gait draw odds (trot, pace, bound): the bound is the hardest to hold at speed
    gait_odds: tuple[float, float, float] = (1.0, 1.0, 1.0)
    # per robot and episode, TOML section [env.randomisation]
    randomisation: Randomisation = field(default_factory=lambda: Randomisation(friction_range=(0.6, 1.4)))
    obs_noise: float = 0.0  # sd of Gaussian noise added to the actor's observation vector
    fall_penalty: float = 10.0  # subtracted from the reward at a fall
    residual_penalty: float = 0.05  # x sum of squared raw residual outputs
    velocity_bonus: float = 0.0  # + this x exp(-(v - omega_v)^2 / sigma^2): sharper velocity shaping
    velocity_bonus_sigma: float = 0.1  # m/s
    # + this x the commanded gait's contact agreement, on top of r_omega's own gait term:
    # feet on the ground through the pattern's stance (the bound's touchdowns come late)
    gait_bonus: float = 0.0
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


@dataclass(frozen=True)
class PolicySettings:
    residual: bool = True
    action_scale: float = 0.2
    action_clip: float = 3.0
    actor_hidden: tuple[int, ...] = (128, 128, 64)
    critic_hidden: tuple[int, ...] = (256, 128, 64)
    activation: str = "elu"
    init_std: float = 0.3
    last_layer_gain: float = 0.01  # a near-zero initial residual: start from the controller


@dataclass(frozen=True)
class TrainConfig:
    total_steps: int = 5_000_000  # env steps (robots x control steps)
    num_envs: int = 256
    seed: int = 0
    save_interval: int = 50  # iterations between checkpoints
    torch_threads: int = 1
    env: EnvSettings = field(default_factory=EnvSettings)
    ppo: PPOSettings = field(default_factory=PPOSettings)
    policy: PolicySettings = field(default_factory=PolicySettings)

    @property
    def steps_per_iteration(self) -> int:
        return self.num_envs * self.ppo.num_steps_per_env

    @property
    def iterations(self) -> int:
        return max(1, -(-self.total_steps // self.steps_per_iteration))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TrainConfig":
        return _build(cls(), data, "")

    @classmethod
    def from_toml(cls, path: Path | str) -> "TrainConfig":
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"config file {str(path)!r} does not exist")
        try:
            data = tomllib.loads(path.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"config file {str(path)!r} is not valid TOML: {exc}") from None
        return cls.from_dict(data)

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def validate(self) -> "TrainConfig":
        if self.num_envs < 1:
            raise ConfigError(f"num_envs must be >= 1, got {self.num_envs}")
        if self.total_steps < 1:
            raise ConfigError(f"total_steps must be >= 1, got {self.total_steps}")
        if self.ppo.num_mini_batches < 1 or self.steps_per_iteration % self.ppo.num_mini_batches:
            raise ConfigError("num_envs x num_steps_per_env must divide into num_mini_batches")
        self.env.randomisation.validate("env.randomisation")
        odds = self.env.gait_odds
        if len(odds) != 3 or min(odds) < 0 or sum(odds) <= 0:
            raise ConfigError(f"gait_odds must be three non-negative numbers, not all 0, got {list(odds)}")
        if self.policy.action_scale <= 0 or self.policy.action_clip <= 0:
            raise ConfigError("action_scale and action_clip must be positive")
        return self


def _build(defaults, data: Any, where: str):
    """`defaults` (a dataclass instance) with the fields `data` sets; sections nest."""
    if not isinstance(data, dict):
        raise ConfigError(f"config section [{where or 'top'}] must be a table")
    fields = {f.name for f in dataclasses.fields(defaults)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise ConfigError(f"unknown config key {(where + '.' if where else '') + unknown[0]!r}")
    values = {}
    for name, value in data.items():
        default = getattr(defaults, name)
        key = f"{where}.{name}" if where else name
        if dataclasses.is_dataclass(default):
            values[name] = _build(default, value, key)
        else:
            values[name] = _coerce(value, default, key)
    return dataclasses.replace(defaults, **values)


def _coerce(value: Any, default: Any, key: str) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"config key {key!r} must be true or false")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key {key!r} must be an integer")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key {key!r} must be a number")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"config key {key!r} must be a string")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)) or (default and len(value) != len(default) and key.endswith(("range", "odds"))):
            raise ConfigError(f"config key {key!r} must be a list like {list(default)}")
        kind = type(default[0]) if default else float
        try:
            return tuple(kind(v) for v in value)
        except (TypeError, ValueError):
            raise ConfigError(f"config key {key!r} must be a list of numbers") from None
    return value
