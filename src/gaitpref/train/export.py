"""Export a policy checkpoint for the robot: ONNX, and the RTNeural JSON Pupper v3's
neural_controller loads.

Both hold the network from observation vector (`gaitpref.policies.learned.OBS_LAYOUT`) to
the raw output u; the caller clips u to +-action_clip and scales it by action_scale (and, for
a residual policy, adds the gait controller's targets; otherwise the default pose).

RTNeural JSON (Keras-style): {"in_shape": [null, D], "layers": [{"type": "dense",
"activation": "elu" | "", "shape": [null, out], "weights": [kernel [in][out], bias [out]]},
...]}, with the observation normalisation folded into the first dense layer
(W' = W / (std + eps) column-wise, b' = b - W' mean), plus the robot figures beside the
layers: kps, kds, action_scale, action_clip, default_joint_pos, joint limits, joint names,
the observation layout and whether the policy is residual on the gait controller."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import torch

from gaitpref.errors import ConfigError
from gaitpref.policies.learned import OBS_DIM, PolicyNet, load_checkpoint, net_from_checkpoint

FORMATS = ("onnx", "rtneural")


def export_onnx(net: PolicyNet, path: Path, check: bool = True, n_check: int = 256) -> float:
    """Write ONNX; with `check`, return the max abs difference to PyTorch on random inputs."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dim = int(net.obs_mean.numel())
    dummy = torch.zeros(1, dim)
    with warnings.catch_warnings():  # the TorchScript exporter is deprecated but simple and exact here
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(net, (dummy,), str(path), input_names=["obs"], output_names=["actions"],
                          dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}}, opset_version=17,
                          dynamo=False)
    if not check:
        return 0.0
    import onnxruntime as ort

    x = _check_inputs(net, n_check)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = session.run(["actions"], {"obs": x})[0]
    with torch.no_grad():
        want = net(torch.from_numpy(x)).numpy()
    return float(np.max(np.abs(got - want)))


def _check_inputs(net: PolicyNet, n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    mean, std = net.obs_mean.numpy(), net.obs_std.numpy()
    return (mean + std * rng.normal(0, 1.5, (n, len(mean)))).astype(np.float32)


def rtneural_dict(net: PolicyNet, payload: dict) -> dict:
    linears = net.linear_layers()
    std = net.obs_std.detach().double().numpy() + net.eps
    mean = net.obs_mean.detach().double().numpy()
    layers = []
    for i, lin in enumerate(linears):
        w = lin.weight.detach().double().numpy()  # (out, in)
        b = lin.bias.detach().double().numpy()
        if i == 0:
            w = w / std[None, :]
            b = b - w @ mean
        last = i == len(linears) - 1
        layers.append({"type": "dense", "activation": "" if last else net.activation,
                       "shape": [None, int(w.shape[0])],
                       "weights": [w.T.astype(np.float32).tolist(), b.astype(np.float32).tolist()]})
    meta, rob = payload["meta"], payload["robot"]
    return {
        "format": "rtneural-dense/1 (gaitpref)",
        "in_shape": [None, int(net.obs_mean.numel())],
        "layers": layers,
        "obs_layout": payload["obs_layout"],
        "residual_on_gait_controller": bool(meta["residual"]),
        "action_scale": float(meta["action_scale"]),
        "action_clip": float(meta["action_clip"]),
        "kps": [float(rob["kp"])] * len(rob["default_pose"]),
        "kds": [float(rob["kd"])] * len(rob["default_pose"]),
        "default_joint_pos": rob["default_pose"],
        "joint_lower_limits": rob["joint_lower"],
        "joint_upper_limits": rob["joint_upper"],
        "joint_names": rob["joint_names"],
        "control_dt": rob["control_dt"],
    }


def rtneural_forward(model: dict, x: np.ndarray) -> np.ndarray:
    """The RTNeural JSON network in numpy (float64), for checking an export."""
    h = np.asarray(x, dtype=np.float64)
    for layer in model["layers"]:
        if layer["type"] != "dense":
            raise ValueError(f"unsupported layer {layer['type']!r}")
        kernel, bias = (np.asarray(w, dtype=np.float64) for w in layer["weights"])
        h = h @ kernel + bias
        act = layer["activation"]
        if act == "elu":
            h = np.where(h > 0, h, np.expm1(np.minimum(h, 0)))
        elif act == "tanh":
            h = np.tanh(h)
        elif act == "relu":
            h = np.maximum(h, 0)
        elif act not in ("", "linear", None):
            raise ValueError(f"unsupported activation {act!r}")
    return h


def export_rtneural(net: PolicyNet, payload: dict, path: Path) -> float:
    """Write the JSON; return the max abs difference of its numpy rebuild to PyTorch."""
    model = rtneural_dict(net, payload)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(model))
    x = _check_inputs(net, 256)
    with torch.no_grad():
        want = net(torch.from_numpy(x)).double().numpy()
    return float(np.max(np.abs(rtneural_forward(json.loads(path.read_text()), x) - want)))


def export(checkpoint: Path | str, fmt: str, out: Path) -> float:
    if fmt not in FORMATS:
        raise ConfigError(f"unknown export format {fmt!r}; expected onnx or rtneural")
    payload = load_checkpoint(checkpoint)
    net = net_from_checkpoint(payload)
    if int(net.obs_mean.numel()) != OBS_DIM:
        raise ConfigError(f"checkpoint observation size {net.obs_mean.numel()} is not {OBS_DIM}")
    return export_onnx(net, out) if fmt == "onnx" else export_rtneural(net, payload, out)
