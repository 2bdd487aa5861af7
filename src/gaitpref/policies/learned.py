"""The learned task-conditioned policy pi(a | s, omega): a small MLP trained with PPO.

The network reads one flat observation vector (`OBS_LAYOUT`, built by `observation_vector`
from the env's observation dict and omega, the same function in training and deployment):

    base angular velocity (3, base frame), gravity in the base frame (3),
    joint positions minus the default pose (12), joint velocities (12),
    previous joint targets minus the default pose (12), omega (5),
    gait phase clock: sin, cos of the commanded gait's phase (2)          -> 49 numbers

and outputs 12 numbers `u`, clipped to +-`action_clip`. Joint targets are

    residual policy:  GaitController(obs, omega) + action_scale * u
    plain policy:     default pose               + action_scale * u

A checkpoint (`torch.save` of a dict, see `save_checkpoint`) records which of the two it
is, the controller's configuration for a residual policy, the observation normaliser and the
MLP weights, plus the robot figures export needs; training runs add their full PPO state
under "train" (stripped from the shipped file).
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from gaitpref.errors import ConfigError
from gaitpref.robot import model as robot
from gaitpref.task.gaits import gait_phase

FORMAT = "gaitpref-policy/1"
OBS_LAYOUT: tuple[tuple[str, int], ...] = (
    ("base_ang_vel", 3), ("gravity", 3), ("joint_pos_rel", 12), ("joint_vel", 12),
    ("last_action_rel", 12), ("omega", 5), ("phase_clock", 2),
)
OBS_DIM = sum(n for _, n in OBS_LAYOUT)
ACTION_DIM = robot.NUM_JOINTS
DEFAULT_CHECKPOINT = "learned.pt"

def phase_clock(time_s: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(N, 2): sin and cos of the commanded (deployed, argmax) gait's phase at `time_s`."""
    phase = gait_phase(time_s, np.argmax(np.atleast_2d(omega)[:, 2:5], axis=1))
    return np.stack([np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)], axis=-1)


def observation_vector(observation: dict[str, np.ndarray], omega: np.ndarray) -> np.ndarray:
    """The network input (N, OBS_DIM) float32 from the env's observation dict and omega (N, 5)."""
    omega = np.atleast_2d(np.asarray(omega, dtype=np.float64))
    parts = [
        observation["base_ang_vel"], observation["gravity"],
        observation["joint_pos"] - robot.DEFAULT_POSE, observation["joint_vel"],
        observation["last_action"] - robot.DEFAULT_POSE, omega,
        phase_clock(observation["time"], omega),
    ]
    return np.concatenate(parts, axis=1).astype(np.float32)


class PolicyNet(nn.Module):
    """Observation normalisation followed by an MLP (Linear, ELU, ..., Linear)."""

    def __init__(self, obs_dim: int = OBS_DIM, hidden: tuple[int, ...] = (128, 128, 64),
                 action_dim: int = ACTION_DIM, activation: str = "elu", eps: float = 1e-2):
        super().__init__()
        if activation not in _ACTIVATIONS:
            raise ConfigError(f"unknown activation {activation!r}; expected one of {', '.join(_ACTIVATIONS)}")
        self.hidden = tuple(int(h) for h in hidden)
        self.activation = activation
        self.eps = float(eps)
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        layers: list[nn.Module] = []
        dims = (obs_dim, *self.hidden)
        for a, b in zip(dims[:-1], dims[1:]):
            layers += [nn.Linear(a, b), _ACTIVATIONS[activation]()]
        layers.append(nn.Linear(dims[-1], action_dim))
        self.mlp = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp((x - self.obs_mean) / (self.obs_std + self.eps))

    def linear_layers(self) -> list[nn.Linear]:
        return [m for m in self.mlp if isinstance(m, nn.Linear)]

    def describe(self) -> dict[str, Any]:
        return {"obs_dim": int(self.obs_mean.numel()), "hidden": list(self.hidden),
                "action_dim": int(self.linear_layers()[-1].out_features),
                "activation": self.activation, "eps": self.eps}

    @classmethod
    def from_description(cls, desc: dict[str, Any]) -> "PolicyNet":
        return cls(desc["obs_dim"], tuple(desc["hidden"]), desc["action_dim"], desc["activation"], desc["eps"])


_ACTIVATIONS = {"elu": nn.ELU, "tanh": nn.Tanh, "relu": nn.ReLU}


@dataclasses.dataclass(frozen=True)
class PolicyMeta:
    """What a checkpoint says about how the network's output becomes joint targets."""

    residual: bool = True  # add the output to the GaitController's joint targets
    action_scale: float = 0.2
    action_clip: float = 3.0  # raw outputs are clipped to +- this before scaling
    controller_config: dict | None = None  # ControllerConfig fields the residual was trained on
    train_steps: int = 0
    train_wall_s: float = 0.0
    train_command: str = ""


def save_checkpoint(path: Path, net: PolicyNet, meta: PolicyMeta, train_state: dict | None = None) -> None:
    lower, upper = robot.joint_limits()
    payload = {
        "format": FORMAT,
        "net": net.describe(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
        "meta": dataclasses.asdict(meta),
        "obs_layout": [list(x) for x in OBS_LAYOUT],
        "robot": {"kp": robot.KP, "kd": robot.KD, "default_pose": robot.DEFAULT_POSE.tolist(),
                  "joint_lower": lower.tolist(), "joint_upper": upper.tolist(),
                  "joint_names": list(robot.JOINT_NAMES), "control_dt": robot.CONTROL_DT},
    }
    if train_state is not None:
        payload["train"] = train_state
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def load_checkpoint(path: Path | str) -> dict:
    """Read a checkpoint; a missing or malformed file is a ConfigError (one line in the CLI)."""
    path = Path(path)
    if path.is_dir():
        path = path / "latest.pt"
    if not path.is_file():
        raise ConfigError(f"checkpoint {str(path)!r} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # noqa: BLE001  (any unreadable file)
        raise ConfigError(f"checkpoint {str(path)!r} is not readable: {type(exc).__name__}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ConfigError(f"checkpoint {str(path)!r} is not a {FORMAT} checkpoint")
    return payload


def net_from_checkpoint(payload: dict) -> PolicyNet:
    net = PolicyNet.from_description(payload["net"])
    net.load_state_dict(payload["state_dict"])
    net.eval()
    return net


class LearnedPolicy:
    """The Policy interface over a checkpointed network (residual on the gait controller or not)."""

    name = "learned"

    def __init__(self, net: PolicyNet, meta: PolicyMeta):
        self.net = net.eval()
        self.meta = meta
        self.controller = None
        if meta.residual:
            from gaitpref.policies.controller import ControllerConfig, GaitController

            cfg = ControllerConfig(**_known_fields(ControllerConfig, meta.controller_config or {}))
            self.controller = GaitController(cfg)

    @classmethod
    def load(cls, path: Path | str) -> "LearnedPolicy":
        payload = load_checkpoint(path)
        meta = PolicyMeta(**_known_fields(PolicyMeta, payload["meta"]))
        return cls(net_from_checkpoint(payload), meta)

    @classmethod
    def load_default(cls) -> "LearnedPolicy":
        path = default_checkpoint_path()
        if not path.is_file():
            raise ConfigError("no learned policy is shipped yet (src/gaitpref/policies/checkpoints/"
                              f"{DEFAULT_CHECKPOINT}); train one with `gaitpref train`")
        return cls.load(path)

    def raw_action(self, observation: dict[str, np.ndarray], omega: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(observation_vector(observation, omega))
        with torch.no_grad():
            u = self.net(x).numpy().astype(np.float64)
        return np.clip(u, -self.meta.action_clip, self.meta.action_clip)

    def act(self, observation: dict[str, np.ndarray], omega: np.ndarray) -> np.ndarray:
        omega = np.atleast_2d(np.asarray(omega, dtype=np.float64))
        residual = self.meta.action_scale * self.raw_action(observation, omega)
        if self.controller is not None:
            return self.controller.act(observation, omega) + residual
        return robot.DEFAULT_POSE + residual


def default_checkpoint_path() -> Path:
    return Path(str(resources.files("gaitpref.policies").joinpath("checkpoints", DEFAULT_CHECKPOINT)))


def _known_fields(cls, values: dict) -> dict:
    names = {f.name for f in dataclasses.fields(cls)}
    out = {k: v for k, v in values.items() if k in names}
    for k, v in out.items():  # TOML/JSON round trips turn tuples into lists
        if isinstance(v, list):
            out[k] = tuple(v)
    return out
