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
from gaitpref.robot import frame as slots
from gaitpref.robot import model as robot
from gaitpref.robot.frame import FRAME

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
    out[:, :, slots.GRAVITY_Z] = -1.0
    return out


def push_frame(buffer: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Newest frame first; the oldest drops off (the robot rotates its buffer right by 36)."""
    return np.concatenate([frame[:, None, :], buffer[:, :-1]], axis=1)


def gait_one_hot(omega: np.ndarray) -> np.ndarray:
    omega = np.atleast_2d(np.asarray(omega, dtype=np.float64))
    return np.eye(GAIT_INPUTS)[gait_index(omega)]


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
    command) and, for resuming, the training state. Only tensors and plain data (`_plain`),
    so that `load_pupper_checkpoint` reads it weights-only."""
    from pathlib import Path

    payload = {"format": CHECKPOINT_FORMAT, "net": net.describe(),
               "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
               "action_spaces": {gait: space.to_dict() for gait, space in spaces.items()},
               "meta": _plain(dict(meta))}
    if train_state is not None:
        payload["train"] = _plain(train_state)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def _plain(value):
    """`value` with numpy arrays as tensors and numpy scalars as Python numbers: torch's
    weights-only unpickler takes tensors, dicts, lists, tuples, str and numbers, no numpy."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, np.generic):
        return value.item()
    return value


def load_pupper_checkpoint(path) -> dict:
    """Read a checkpoint (a file, or a run directory's latest.pt), weights only: torch's
    restricted unpickler, which builds tensors and plain data and never calls anything a file
    names (weights_only=False would run whatever code a crafted .pt holds). A missing, foreign,
    hostile or incomplete file is a ConfigError naming it."""
    import pickle
    from pathlib import Path

    path = Path(path)
    if path.is_dir():
        path = path / "latest.pt"
    if not path.exists():
        raise ConfigError(f"checkpoint {str(path)!r} does not exist")
    if not path.is_file():  # a FIFO or a device would block or never end
        raise ConfigError(f"checkpoint {str(path)!r} is not a regular file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if "GLOBAL" not in str(exc):  # the restricted unpickler met bytes, not a class to build
            raise ConfigError(f"checkpoint {str(path)!r} is not readable: not a torch checkpoint") from None
        raise ConfigError(f"checkpoint {str(path)!r} refused: it holds objects other than tensors and "
                          "plain data, which loading could run as code; it was not loaded") from None
    except Exception as exc:  # noqa: BLE001  (any unreadable file)
        raise ConfigError(f"checkpoint {str(path)!r} is not readable: {type(exc).__name__}") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"checkpoint {str(path)!r} is not a {CHECKPOINT_FORMAT} checkpoint")
    _check_payload(payload, path)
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


def _check_payload(payload: dict, path) -> None:
    """The keys every reader uses, checked once here (a file without them was a KeyError
    traceback in export, eval-policy and train --resume)."""
    def bad(what: str) -> ConfigError:
        return ConfigError(f"checkpoint {str(path)!r} is incomplete: {what}")

    desc = payload.get("net")
    if not isinstance(desc, dict) or any(k not in desc for k in ("history", "hidden", "activation", "eps")):
        raise bad("'net' must describe the network (history, hidden, activation, eps)")
    sizes = desc["hidden"]
    # bounded before the net is built: a crafted description would otherwise allocate any size
    if not (_whole(desc["history"], 1, 64) and isinstance(sizes, (list, tuple)) and 1 <= len(sizes) <= 16
            and all(_whole(h, 1, 8192) for h in sizes)):
        raise bad("'net' must have history in [1, 64] and 1-16 hidden layers of 1-8192 units")
    if not isinstance(payload.get("state_dict"), dict) or not all(
            isinstance(v, torch.Tensor) for v in payload["state_dict"].values()):
        raise bad("'state_dict' must map names to tensors")
    if not isinstance(payload.get("meta"), dict):
        raise bad("'meta' must be a table")
    try:
        net_from_checkpoint(payload)
    except (ConfigError, KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise bad(f"its weights do not fit its network: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    try:
        action_spaces_from_checkpoint(payload)
    except ConfigError as exc:
        raise bad(str(exc)) from None
    train = payload.get("train")
    if train is not None:
        if not isinstance(train, dict) or any(k not in train for k in ("iteration", "steps", "wall_s", "config")):
            raise bad("'train' must hold iteration, steps, wall_s and config")
        if not isinstance(train["config"], dict) or not all(
                isinstance(train[k], (int, float)) and not isinstance(train[k], bool) and train[k] >= 0
                for k in ("iteration", "steps", "wall_s")):
            raise bad("'train' holds a malformed iteration, steps, wall_s or config")


def _whole(value, lo: int, hi: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi


def training_state(payload: dict, path) -> dict:
    """The checkpoint's training state (for --resume), or a ConfigError if it holds none."""
    if "train" not in payload:
        raise ConfigError(f"checkpoint {str(path)!r} holds no training state (a shipped policy?)")
    return payload["train"]


def net_from_checkpoint(payload: dict) -> PupperNet:
    net = PupperNet.from_description(payload["net"])
    net.load_state_dict(payload["state_dict"])
    return net.eval()
