"""Gait policies in the Pupper v3 robot's own format: what its `neural_controller` runs.

The robot's contract (shared/reference/pupper-v3.md sections 4-5): each policy tick it builds
a 36-float frame

    base angular velocity, body frame (3) | gravity in the body frame R^T (0, 0, -1) (3) |
    command vx, vy, yaw rate (3) | desired world z in the body frame (3) |
    joint angles - default pose (12) | last action u (12)

stacks the newest H frames first (36 H floats), runs a dense network whose last layer is tanh,
and sends joint targets clamp(default + scale u, lower, upper) with the policy's own per-joint
scale and gains (gaitpref.policies.action_space; the published policy's are 0.75, kp 5, kd 0.25).
omega reaches it through the robot's channels: velocity as `/cmd_vel` linear x, pitch p as the
`/cmd_pose` orientation that rotates about body +y by -p (so the desired-up slot holds
(sin p, 0, cos p); + p = nose up), and the gait as which of three controllers runs.

`PupperNet` is one network for all three gaits: it reads the 36 H frame history plus the
gait as a one-hot (3) and outputs tanh(.) (12). Exported for gait g, the one-hot folds into
the first layer's bias (and the input normalisation into its weights), which gives exactly
the robot's network, 36 H inputs, for that gait (gaitpref.train.export). `PupperPolicy` runs
it in simulation through the `Policy` interface, building the frames as the robot does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from gaitpref.errors import ConfigError
from gaitpref.policies import action_space
from gaitpref.policies.action_space import ACTION_SPACES, ActionSpace
from gaitpref.robot import model as robot

FRAME = 36
GAIT_INPUTS = 3
DEFAULT_HISTORY = 4  # the robot's published policy uses 4 frames


def desired_up(pitch: np.ndarray) -> np.ndarray:
    """(N, 3): world z seen from a body pitched nose-up by `pitch` (the /cmd_pose slot)."""
    pitch = np.asarray(pitch, dtype=np.float64)
    return np.stack([np.sin(pitch), np.zeros_like(pitch), np.cos(pitch)], axis=-1)


def robot_frames(observation: dict[str, np.ndarray], omega: np.ndarray, last_u: np.ndarray) -> np.ndarray:
    """The robot's 36-float frame (N, 36) from the env's observation dict, omega (N, 5) and the
    previous raw network output u (N, 12)."""
    omega = np.atleast_2d(np.asarray(omega, dtype=np.float64))
    n = len(omega)
    command = np.zeros((n, 3))
    command[:, 0] = omega[:, 0]
    return np.concatenate([observation["base_ang_vel"], observation["gravity"], command,
                           desired_up(omega[:, 1]), observation["joint_pos"] - robot.DEFAULT_POSE,
                           last_u], axis=1)


def empty_history(n: int, history: int) -> np.ndarray:
    """The robot's initial buffer (N, H, 36): zeros but gravity z = -1 in every frame."""
    out = np.zeros((n, history, FRAME))
    out[:, :, 5] = -1.0
    return out


def push_frame(buffer: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Newest frame first; the oldest drops off (the robot rotates its buffer right by 36)."""
    return np.concatenate([frame[:, None, :], buffer[:, :-1]], axis=1)


def gait_one_hot(omega: np.ndarray) -> np.ndarray:
    omega = np.atleast_2d(np.asarray(omega, dtype=np.float64))
    return np.eye(GAIT_INPUTS)[np.argmax(omega[:, 2:5], axis=1)]


def network_input(history: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(N, 36 H + 3) float32: the flattened frame history, newest first, and the gait one-hot."""
    return np.concatenate([history.reshape(len(history), -1), gait_one_hot(omega)], axis=1).astype(np.float32)


def gait_index(omega: np.ndarray) -> np.ndarray:
    return np.argmax(np.atleast_2d(np.asarray(omega, dtype=np.float64))[:, 2:5], axis=1)


_ACTIVATIONS = {"elu": nn.ELU, "tanh": nn.Tanh, "relu": nn.ReLU}


class PupperNet(nn.Module):
    """Input normalisation, an MLP, tanh: (N, 36 H + 3) -> u (N, 12) in (-1, 1).
    `pre_tanh` is what PPO's Gaussian is centred on (the robot runs tanh of it)."""

    def __init__(self, history: int = DEFAULT_HISTORY, hidden: tuple[int, ...] = (256, 128, 128),
                 activation: str = "elu", eps: float = 1e-2):
        super().__init__()
        if activation not in _ACTIVATIONS:
            raise ConfigError(f"unknown activation {activation!r}; expected one of {', '.join(_ACTIVATIONS)}")
        if history < 1:
            raise ConfigError(f"history must be >= 1 frame, got {history}")
        self.history = int(history)
        self.hidden = tuple(int(h) for h in hidden)
        self.activation = activation
        self.eps = float(eps)
        dim = FRAME * self.history + GAIT_INPUTS
        self.register_buffer("obs_mean", torch.zeros(dim))
        self.register_buffer("obs_std", torch.ones(dim))
        layers: list[nn.Module] = []
        dims = (dim, *self.hidden)
        for a, b in zip(dims[:-1], dims[1:]):
            layers += [nn.Linear(a, b), _ACTIVATIONS[activation]()]
        layers.append(nn.Linear(dims[-1], robot.NUM_JOINTS))
        self.mlp = nn.Sequential(*layers)

    @property
    def input_dim(self) -> int:
        return FRAME * self.history + GAIT_INPUTS

    def pre_tanh(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp((x - self.obs_mean) / (self.obs_std + self.eps))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.pre_tanh(x))

    def linear_layers(self) -> list[nn.Linear]:
        return [m for m in self.mlp if isinstance(m, nn.Linear)]

    def describe(self) -> dict[str, Any]:
        return {"history": self.history, "hidden": list(self.hidden), "activation": self.activation,
                "eps": self.eps}

    @classmethod
    def from_description(cls, desc: dict[str, Any]) -> "PupperNet":
        return cls(int(desc["history"]), tuple(desc["hidden"]), desc["activation"], float(desc["eps"]))


class PupperPolicy:
    """The `Policy` interface over a PupperNet: frames built as the robot builds them, its
    history, targets through each gait's action space (the one it was trained in). New
    episodes (time 0) start from the robot's initial buffer and a zero last action."""

    name = "learned"

    def __init__(self, net: PupperNet, spaces: dict[str, ActionSpace] = ACTION_SPACES):
        self.net = net.eval()
        self.spaces = dict(spaces)
        self.lower, self.upper = robot.joint_limits()
        self._history: np.ndarray | None = None
        self._last_u: np.ndarray | None = None

    def raw_action(self, observation: dict[str, np.ndarray], omega: np.ndarray) -> np.ndarray:
        n = len(observation["time"])
        if self._history is None or len(self._history) != n:
            self._history = empty_history(n, self.net.history)
            self._last_u = np.zeros((n, robot.NUM_JOINTS))
        fresh = np.asarray(observation["time"]) < 1e-9
        if fresh.any():
            self._history[fresh] = empty_history(int(fresh.sum()), self.net.history)
            self._last_u[fresh] = 0.0
        self._history = push_frame(self._history, robot_frames(observation, omega, self._last_u))
        with torch.no_grad():
            u = self.net(torch.from_numpy(network_input(self._history, omega))).numpy().astype(np.float64)
        self._last_u = u
        return u

    def act(self, observation: dict[str, np.ndarray], omega: np.ndarray) -> np.ndarray:
        return action_space.targets(self.raw_action(observation, omega), gait_index(omega),
                                    self.lower, self.upper, self.spaces)

    @classmethod
    def load(cls, path) -> "PupperPolicy":
        payload = load_pupper_checkpoint(path)
        return cls(net_from_checkpoint(payload), action_spaces_from_checkpoint(payload))

    @classmethod
    def load_default(cls) -> "PupperPolicy":
        path = default_checkpoint_path()
        if not path.is_file():
            raise ConfigError("no learned policy is shipped (src/gaitpref/policies/checkpoints/"
                              f"{DEFAULT_CHECKPOINT}); train one with `gaitpref train`")
        return cls.load(path)


DEFAULT_CHECKPOINT = "learned.pt"


def default_checkpoint_path():
    from importlib import resources
    from pathlib import Path

    return Path(str(resources.files("gaitpref.policies").joinpath("checkpoints", DEFAULT_CHECKPOINT)))


# checkpoints ---------------------------------------------------------------------------------
CHECKPOINT_FORMAT = "gaitpref-pupper-policy/1"


def save_pupper_checkpoint(path, net: PupperNet, meta: dict, train_state: dict | None = None,
                           spaces: dict[str, ActionSpace] = ACTION_SPACES) -> None:
    """A dict: format, the net's description and weights (normalisation included), each
    gait's action space (what the net's u means), `meta` (how it was made: steps, wall time,
    command) and, for resuming, the training state."""
    from pathlib import Path

    payload = {"format": CHECKPOINT_FORMAT, "net": net.describe(),
               "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
               "action_spaces": {gait: space.to_dict() for gait, space in spaces.items()},
               "meta": dict(meta)}
    if train_state is not None:
        payload["train"] = train_state
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def load_pupper_checkpoint(path) -> dict:
    """Read a checkpoint (a file, or a run directory's latest.pt); a missing or foreign file is
    a ConfigError."""
    from pathlib import Path

    path = Path(path)
    if path.is_dir():
        path = path / "latest.pt"
    if not path.is_file():
        raise ConfigError(f"checkpoint {str(path)!r} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # noqa: BLE001  (any unreadable file)
        raise ConfigError(f"checkpoint {str(path)!r} is not readable: {type(exc).__name__}") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"checkpoint {str(path)!r} is not a {CHECKPOINT_FORMAT} checkpoint")
    return payload


def action_spaces_from_checkpoint(payload: dict) -> dict[str, ActionSpace]:
    """Each gait's action space as the checkpoint declares it; checkpoints from before the
    declaration were trained through the published policy's 0.75 (action_space.LEGACY)."""
    from gaitpref.task.omega import GAITS

    declared = payload.get("action_spaces")
    if declared is None:
        return {gait: action_space.LEGACY for gait in GAITS}
    if not isinstance(declared, dict) or set(declared) != set(GAITS):
        raise ConfigError(f"checkpoint's action_spaces must name the gaits {', '.join(GAITS)}")
    return {gait: ActionSpace.from_dict(declared[gait], f"checkpoint's {gait} action space") for gait in GAITS}


def net_from_checkpoint(payload: dict) -> PupperNet:
    net = PupperNet.from_description(payload["net"])
    net.load_state_dict(payload["state_dict"])
    return net.eval()
