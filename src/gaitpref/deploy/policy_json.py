"""The policy JSON the Pupper v3's `neural_controller` loads: reader, loader checks, numpy forward.

Written from the robot's own source (Nate711/pupperv3-monorepo @ 11b6d52; pupper-v3.md
sections 4.1 and 5 list each rule with its file):

- RTNeural (`modules/RTNeural/RTNeural/model_loader.h`, `parseJson<float>`) reads `in_shape`
  (its last element is the input size) and `layers`; each dense layer is `{"type": "dense",
  "shape": [null, out], "weights": [W, b], "activation": "elu" | "tanh" | ... | ""}` with W as
  `in` rows of `out` numbers (y = x W + b) and b of `out` numbers. RTNeural does not check the
  weight sizes (short rows are zero-filled, long ones throw), silently skips unknown layer
  types and crashes on unknown activations; this reader refuses all of those.
- The controller (`src/neural_controller.cpp`, `on_init`) then reads `kp`, `kd` (scalars only:
  broadcast to 12 joints), `action_scale` (scalar or 12), `default_joint_pos`,
  `joint_lower_limits`, `joint_upper_limits` (12 each), `use_imu` (bool),
  `observation_history` H (int); requires `in_shape[1] == 36 H`; and checks that every
  12-vector it ends up with (JSON over the yaml parameters) has 12 entries. Other keys are
  ignored.

Stricter than the robot, on purpose (each would make the robot misbehave rather than fail):
NaN or Infinity anywhere (JSON has neither; the robot's parser refuses them), booleans where
numbers belong, lower limits above upper ones (std::clamp is undefined then), fewer than 12
network outputs (the robot reads 12 regardless).

`RobotPolicy.forward` is the network in float32, as RTNeural<float> runs it. The robot reads
the first 12 outputs.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gaitpref.errors import ConfigError
from gaitpref.robot.frame import FRAME  # kSingleObservationSize in neural_controller.hpp
from gaitpref.robot.model import DEFAULT_POSE, JOINT_NAMES, NUM_JOINTS  # NUM_JOINTS: kActionSize
ACTIVATIONS = ("tanh", "relu", "sigmoid", "softmax", "elu")  # RTNeural's createActivation
DENSE_TYPES = ("dense", "time-distributed-dense")
OTHER_RTNEURAL_TYPES = ("conv1d", "conv2d", "gru", "lstm", "prelu", "batchnorm", "batchnorm2d")


class PolicyJsonError(ConfigError):
    """A policy JSON the robot's neural_controller would refuse or misrun."""


@dataclass(frozen=True)
class ControllerParams:
    """A NeuralController's yaml parameters: defaults of `neural_controller_parameters.yaml`,
    overridden by the `neural_controller` block of `launch/config.yaml` (and the controller
    manager's `update_rate`). kps, kds, action_scales and the limits have no yaml value there:
    the policy JSON must supply them."""

    update_rate_hz: float = 520.0  # config.yaml controller_manager.update_rate
    repeat_action: int = 10  # config.yaml: one inference per 10 ticks, 52 Hz
    init_duration: float = 1.0  # config.yaml neural_controller (s)
    fade_in_duration: float = 1.0  # config.yaml neural_controller (s)
    init_kps: tuple[float, ...] = (7.5,) * NUM_JOINTS  # config.yaml
    init_kds: tuple[float, ...] = (0.25,) * NUM_JOINTS  # config.yaml
    default_joint_pos: tuple[float, ...] = tuple(DEFAULT_POSE)  # config.yaml's, the model's default pose
    gain_multiplier: float = 1.0  # config.yaml
    estop_kd: float = 0.1  # config.yaml neural_controller
    max_body_angle: float = 1.5  # config.yaml (rad)
    observation_limit: float = 100.0  # parameters.yaml default
    observation_history: int = 1  # parameters.yaml default; the JSON overrides it
    use_imu: bool = True  # parameters.yaml default
    kps: tuple[float, ...] = ()
    kds: tuple[float, ...] = ()
    action_scales: tuple[float, ...] = ()
    joint_lower_limits: tuple[float, ...] = ()
    joint_upper_limits: tuple[float, ...] = ()

    @property
    def policy_dt(self) -> float:
        return self.repeat_action / self.update_rate_hz


@dataclass(frozen=True, eq=False)
class Layer:
    kernel: np.ndarray  # (in, out) float32
    bias: np.ndarray  # (out,) float32
    activation: str  # "" = linear


@dataclass(frozen=True, eq=False)
class RobotPolicy:
    """A loaded, checked policy JSON: the network and the 12-vectors the controller uses."""

    layers: tuple[Layer, ...]
    history: int
    kps: np.ndarray
    kds: np.ndarray
    action_scales: np.ndarray
    default_joint_pos: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    use_imu: bool
    params: ControllerParams = field(default_factory=ControllerParams)
    source: str = "<dict>"
    extra: dict = field(default_factory=dict)  # keys the robot ignores (e.g. gaitpref's metadata)

    @property
    def input_size(self) -> int:
        return FRAME * self.history

    def forward(self, observation: np.ndarray) -> np.ndarray:
        """(N, 36 H) -> the first 12 outputs (N, 12), float32 throughout as on the robot."""
        h = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        for layer in self.layers:
            if layer.kernel.size:  # an "activation" layer has no weights
                h = h @ layer.kernel + layer.bias
            h = activate(h, layer.activation)
        return h[:, :NUM_JOINTS]


def activate(h: np.ndarray, name: str) -> np.ndarray:
    if name == "":
        return h
    if name == "elu":  # RTNeural's ELu, alpha 1
        return np.where(h > 0, h, np.expm1(np.minimum(h, 0))).astype(h.dtype)
    if name == "tanh":
        return np.tanh(h)
    if name == "relu":
        return np.maximum(h, 0)
    if name == "sigmoid":
        return (1 / (1 + np.exp(-h))).astype(h.dtype)
    if name == "softmax":
        e = np.exp(h - h.max(axis=-1, keepdims=True))
        return e / e.sum(axis=-1, keepdims=True)
    raise PolicyJsonError(f"unknown activation {name!r}")


# reading -------------------------------------------------------------------------------------
def _refuse_constant(name: str):
    raise ValueError(f"{name} is not valid JSON (the robot's parser refuses it)")


def read_json(path: Path | str) -> dict:
    """The file's top-level object; unreadable files and non-JSON are PolicyJsonError."""
    from gaitpref.files import load_json

    return load_json(path, "policy JSON", PolicyJsonError, parse_constant=_refuse_constant)


def load_policy(source: Path | str | dict, params: ControllerParams = ControllerParams()) -> RobotPolicy:
    """Check a policy JSON (a path or an already parsed dict) as the robot's loader does and
    return it ready to run. Each refused rule is one PolicyJsonError naming the key."""
    if isinstance(source, dict):
        doc, name = source, "policy JSON"
    else:
        doc, name = read_json(source), Path(source).name
    if not isinstance(doc, dict):
        raise PolicyJsonError(f"{name}: the top level must be a JSON object, got {_kind(doc)}")
    _check_finite(doc, name, "")

    # RTNeural's parseJson: in_shape and layers
    if "in_shape" not in doc:
        raise PolicyJsonError(f"{name}: 'in_shape' is missing (the robot requires [null, 36 x observation_history])")
    in_shape = doc["in_shape"]
    if not isinstance(in_shape, list) or len(in_shape) != 2 or not _is_int(in_shape[1]):
        raise PolicyJsonError(f"{name}: 'in_shape' must be [null, N] with N an integer (the robot reads "
                              f"element [1], RTNeural the last), got {json.dumps(in_shape)}")
    n_in = int(in_shape[1])
    layers = _read_layers(doc, name, n_in)
    # neural_controller on_init: metadata over the yaml parameters
    kps = _scalar_broadcast(doc, name, "kp", params.kps)
    kds = _scalar_broadcast(doc, name, "kd", params.kds)
    for key, gains in (("kp", kps), ("kd", kds)):
        if gains and min(gains) < 0:  # a negative gain pushes the joint away from its target
            raise PolicyJsonError(f"{name}: '{key}' must not be negative, got {gains[0]:g}")
    scales = _mixed(doc, name, "action_scale", params.action_scales)
    default = _vector(doc, name, "default_joint_pos", params.default_joint_pos)
    lower = _vector(doc, name, "joint_lower_limits", params.joint_lower_limits)
    upper = _vector(doc, name, "joint_upper_limits", params.joint_upper_limits)
    use_imu, history = _imu_and_history(doc, name, params)
    if n_in != history * FRAME:
        raise PolicyJsonError(f"{name}: in_shape[1] = {n_in} but observation_history ({history}) x {FRAME} = "
                              f"{history * FRAME}; the robot refuses the policy")
    _check_sizes(name, {"action_scales": scales, "kps": kps, "kds": kds, "init_kps": params.init_kps,
                        "init_kds": params.init_kds, "default_joint_pos": default, "joint_lower_limits": lower,
                        "joint_upper_limits": upper})
    lower_a, upper_a = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    bad = np.flatnonzero(lower_a > upper_a)
    if len(bad):
        i = int(bad[0])
        raise PolicyJsonError(f"{name}: joint {JOINT_NAMES[i]} has lower limit {lower_a[i]:g} above upper {upper_a[i]:g}")
    known = {"in_shape", "layers", "kp", "kd", "action_scale", "default_joint_pos", "joint_lower_limits",
             "joint_upper_limits", "use_imu", "observation_history"}
    return RobotPolicy(
        layers=layers, history=history,
        kps=np.asarray(kps, dtype=np.float64), kds=np.asarray(kds, dtype=np.float64),
        action_scales=np.asarray(scales, dtype=np.float64),
        default_joint_pos=np.asarray(default, dtype=np.float64), lower=lower_a, upper=upper_a,
        use_imu=bool(use_imu), params=params, source=name,
        extra={k: v for k, v in doc.items() if k not in known})


def _imu_and_history(doc: dict, name: str, params: ControllerParams) -> tuple[bool, int]:
    """use_imu and observation_history: the JSON's, else config.yaml's."""
    use_imu = params.use_imu
    if "use_imu" in doc:
        if not isinstance(doc["use_imu"], bool):
            raise PolicyJsonError(f"{name}: 'use_imu' must be true or false, got {json.dumps(doc['use_imu'])}")
        use_imu = doc["use_imu"]
    history = params.observation_history
    if "observation_history" in doc:
        history = doc["observation_history"]
        if not _is_int(history) or history < 1:
            raise PolicyJsonError(f"{name}: 'observation_history' must be a positive integer, got {json.dumps(history)}")
        history = int(history)
    return use_imu, history


def _check_sizes(name: str, sizes: dict[str, list]) -> None:
    """check_param_vector_size: every per-joint parameter has one entry per joint."""
    for key, values in sizes.items():
        if len(values) != NUM_JOINTS:
            hint = " (not in config.yaml either: the JSON must supply it)" if len(values) == 0 else ""
            raise PolicyJsonError(f"{name}: {key} has {len(values)} entries, expected {NUM_JOINTS}{hint}")


def _read_layers(doc: dict, name: str, n_in: int) -> tuple[Layer, ...]:
    if "layers" not in doc:
        raise PolicyJsonError(f"{name}: 'layers' is missing")
    if not isinstance(doc["layers"], list) or not doc["layers"]:
        raise PolicyJsonError(f"{name}: 'layers' must be a non-empty list, got {_kind(doc['layers'])}")
    out: list[Layer] = []
    size = n_in
    for k, layer in enumerate(doc["layers"]):
        where = f"{name}: layers[{k}]"
        if not isinstance(layer, dict):
            raise PolicyJsonError(f"{where} must be an object, got {_kind(layer)}")
        kind = layer.get("type")
        if kind in OTHER_RTNEURAL_TYPES:
            raise PolicyJsonError(f"{where}: type {kind!r} is RTNeural's but not a dense network; the harness "
                                  f"runs dense and activation layers only")
        if kind not in (*DENSE_TYPES, "activation"):
            raise PolicyJsonError(f"{where}: unknown type {kind!r} (RTNeural would skip the layer silently); "
                                  f"expected 'dense'")
        activation = layer.get("activation", "")
        if not isinstance(activation, str):
            raise PolicyJsonError(f"{where}: 'activation' must be a string, got {_kind(activation)}")
        if activation not in ("", *ACTIVATIONS):
            raise PolicyJsonError(f"{where}: unknown activation {activation!r} (RTNeural would add an empty layer "
                                  f"and crash); expected one of {', '.join(ACTIVATIONS)} or \"\"")
        for key in ("shape", "weights"):  # RTNeural reads both with .at() for every layer type
            if key not in layer:
                raise PolicyJsonError(f"{where}: '{key}' is missing")
        shape = layer["shape"]
        if not isinstance(shape, list) or not shape or not _is_int(shape[-1]) or shape[-1] < 1:
            raise PolicyJsonError(f"{where}: 'shape' must be [null, out] with out a positive integer, "
                                  f"got {json.dumps(shape)}")
        width = int(shape[-1])
        if kind == "activation":
            if width != size:
                raise PolicyJsonError(f"{where}: an activation layer of size {width} after a layer of size {size}")
            out.append(Layer(np.zeros((0, 0), np.float32), np.zeros(0, np.float32), activation))
            continue
        weights = layer["weights"]
        if not isinstance(weights, list) or len(weights) != 2:
            raise PolicyJsonError(f"{where}: 'weights' must be [kernel, bias], got {_kind(weights)}"
                                  + (f" of {len(weights)}" if isinstance(weights, list) else ""))
        kernel = _array(weights[0], f"{where} kernel")
        bias = _array(weights[1], f"{where} bias")
        if kernel.shape != (size, width):
            raise PolicyJsonError(f"{where}: kernel is {_shape(kernel)}, expected {size} rows (inputs) of {width} "
                                  f"(outputs): [in][out], the transpose of a PyTorch Linear.weight")
        if bias.shape != (width,):
            raise PolicyJsonError(f"{where}: bias is {_shape(bias)}, expected {width} numbers")
        out.append(Layer(kernel.astype(np.float32), bias.astype(np.float32), activation))
        size = width
    if size < NUM_JOINTS:
        raise PolicyJsonError(f"{name}: the network has {size} outputs; the robot reads {NUM_JOINTS} (one per joint)")
    return tuple(out)


def _array(value: Any, where: str) -> np.ndarray:
    if not isinstance(value, list):
        raise PolicyJsonError(f"{where} must be a list, got {_kind(value)}")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise PolicyJsonError(f"{where} is not a rectangular array of numbers") from None
    if not np.all(np.isfinite(arr)):  # null entries come through as NaN
        raise PolicyJsonError(f"{where} holds a null or non-finite entry")
    return arr


def _scalar_broadcast(doc: dict, name: str, key: str, fallback: tuple) -> tuple:
    """set_param_from_json_scalar: one number, copied to all 12 joints."""
    if key not in doc:
        return tuple(fallback)
    value = doc[key]
    if not _is_number(value):
        raise PolicyJsonError(f"{name}: '{key}' must be one number (the robot broadcasts it to all {NUM_JOINTS} "
                              f"joints and refuses a list), got {_kind(value)}")
    return (float(value),) * NUM_JOINTS


def _mixed(doc: dict, name: str, key: str, fallback: tuple) -> tuple:
    if key in doc and isinstance(doc[key], list):
        return _vector(doc, name, key, fallback)
    return _scalar_broadcast(doc, name, key, fallback)


def _vector(doc: dict, name: str, key: str, fallback: tuple) -> tuple:
    """set_param_from_json_vector: exactly 12 numbers."""
    if key not in doc:
        return tuple(fallback)
    value = doc[key]
    if not isinstance(value, list) or len(value) != NUM_JOINTS:
        size = len(value) if isinstance(value, list) else _kind(value)
        raise PolicyJsonError(f"{name}: '{key}' must be a list of {NUM_JOINTS} numbers (one per joint, the "
                              f"robot's joint order), got {size}")
    if not all(_is_number(v) for v in value):
        raise PolicyJsonError(f"{name}: '{key}' must hold numbers only")
    return tuple(float(v) for v in value)


def _check_finite(value: Any, name: str, where: str) -> None:
    """Python's json reads NaN/Infinity only through parse_constant (refused there); a dict
    passed in directly may still hold them."""
    if isinstance(value, float) and not math.isfinite(value):
        raise PolicyJsonError(f"{name}: {where or 'a value'} is {value} (not valid JSON; the robot's parser refuses it)")
    if isinstance(value, dict):
        for k, v in value.items():
            if k != "layers":  # weights are checked as arrays
                _check_finite(v, name, k)
    elif isinstance(value, list) and value and not isinstance(value[0], list):
        for v in value:
            _check_finite(v, name, where)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _kind(value: Any) -> str:
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return {dict: "an object", str: "a string", bool: "a boolean", type(None): "null"}.get(type(value), type(value).__name__)


def _shape(arr: np.ndarray) -> str:
    return " x ".join(str(s) for s in arr.shape) if arr.ndim else "a number"
