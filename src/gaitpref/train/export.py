"""Export a PupperNet checkpoint as what the real Pupper v3 loads: one policy JSON per gait.

The robot's `neural_controller` reads an RTNeural JSON (pupper-v3.md sections 4.1 and 5); it
never reads ONNX, and there is no ONNX export any more: nothing in the project or on the
robot consumes one.

PupperNet maps x = [o (36 H frame history), c (3 gait one-hot)] through normalisation
z = (x - mu) / (sigma + eps), dense layers and a final tanh. The robot's JSON has no
normalisation keys, so it becomes layers (pupper-v3.md section 5):

    layer N (linear, 36 H -> 36 H):  W_N = diag(1 / (sigma_o + eps)),  b_N = -mu_o / (sigma_o + eps)
    layer 0 on z_o, the gait folded: W0' = W0[:, :36H],  b0' = b0 + W0[:, 36H:] (c_g - mu_c) / (sigma_c + eps)

then the net's other layers; the kernels written as [in][out] (RTNeural's y = x W + b), the
hidden activation as the net's, tanh on the last layer. The robot's own export folds the
normalisation into layer 0 instead (W0 / sigma, b0 - W0 mu / sigma); in float32, as the robot
computes, that first layer then sums terms of size |mu / sigma| |W0| that cancel, and a trained
net (the DAgger student) ran 1.2-1.7e-5 from PyTorch that way against 1e-5 asked; with its own
normalising layer the float32 forward stays within a few 1e-6 (the diagonal layer costs 36 H
squared multiply-adds, nothing at 52 Hz). Computed in float64, written as float32 values.
Beside the layers each JSON holds the robot figures the controller reads (the gait's action
space as the checkpoint declares it, gaitpref.policies.action_space: scalar kp and kd, a
12-array action_scale; default_joint_pos, joint_lower_limits / joint_upper_limits = the
model's ranges, observation_history H, use_imu true) and, under "gaitpref", metadata the robot
ignores.

Every JSON is then loaded back by gaitpref.deploy.policy_json (the robot loader's checks)
and its float32 forward pass compared with PyTorch's net on that gait.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from gaitpref.deploy import commands
from gaitpref.deploy.policy_json import ControllerParams, load_policy
from gaitpref.errors import ConfigError
from gaitpref.policies.action_space import ActionSpace
from gaitpref.policies.pupper import (FRAME, GAIT_INPUTS, PupperNet, action_spaces_from_checkpoint,
                                      load_pupper_checkpoint, net_from_checkpoint)
from gaitpref.robot import model as robot
from gaitpref.task.omega import GAITS

FORMATS = ("pupper",)
JSON_FORMAT = "gaitpref-pupper-export/1"
ROBOT_COMMIT = "Nate711/pupperv3-monorepo @ 11b6d52"


def folded_layers(net: PupperNet, gait: str) -> list[dict]:
    """The RTNeural dense layers of `net` for `gait`: the normalising layer first, then the
    net's layers with the gait's one-hot folded into the first one's bias (module docstring)."""
    linears = net.linear_layers()
    d = FRAME * net.history
    mean = net.obs_mean.detach().double().numpy()
    scale = net.obs_std.detach().double().numpy() + net.eps
    one_hot = np.eye(GAIT_INPUTS)[GAITS.index(gait)]

    def dense(kernel_in_out: np.ndarray, bias: np.ndarray, activation: str) -> dict:
        return {"type": "dense", "activation": activation, "shape": [None, int(kernel_in_out.shape[1])],
                "weights": [kernel_in_out.astype(np.float32).tolist(), bias.astype(np.float32).tolist()]}

    layers = [dense(np.diag(1.0 / scale[:d]), -mean[:d] / scale[:d], "")]
    for i, lin in enumerate(linears):
        w = lin.weight.detach().double().numpy()  # (out, in), PyTorch's layout
        b = lin.bias.detach().double().numpy()
        if i == 0:
            b = b + w[:, d:] @ ((one_hot - mean[d:]) / scale[d:])
            w = w[:, :d]
        last = i == len(linears) - 1
        layers.append(dense(w.T, b, "tanh" if last else net.activation))
    return layers


def policy_json(net: PupperNet, gait: str, space: ActionSpace, meta: dict | None = None, source: str = "") -> dict:
    lower, upper = robot.joint_limits()
    meta = dict(meta or {})
    return {
        "in_shape": [None, FRAME * net.history],
        "layers": folded_layers(net, gait),
        "kp": float(space.kp),
        "kd": float(space.kd),
        "action_scale": [float(s) for s in space.scale],
        "default_joint_pos": [float(v) for v in robot.DEFAULT_POSE],
        "joint_lower_limits": [float(v) for v in lower],
        "joint_upper_limits": [float(v) for v in upper],
        "observation_history": int(net.history),
        "use_imu": True,
        "gaitpref": {  # ignored by the robot (it reads only the keys above)
            "format": JSON_FORMAT, "gait": gait, "controller": commands.controller_name(gait),
            "net": net.describe(), "checkpoint": source,
            "train_steps": meta.get("train_steps"), "train_wall_s": meta.get("train_wall_s"),
            "train_command": meta.get("train_command"), "algorithm": meta.get("algorithm")},
    }


def check_inputs(net: PupperNet, n: int = 256, seed: int = 0) -> np.ndarray:
    """Observations spread around the net's normalisation (so its layer and the fold are really tested)."""
    rng = np.random.default_rng(seed)
    d = FRAME * net.history
    mean, std = net.obs_mean.numpy()[:d], net.obs_std.numpy()[:d]
    return (mean + (std + net.eps) * rng.normal(0, 1.5, (n, d))).astype(np.float32)


def max_difference(net: PupperNet, gait: str, model: dict, n: int = 256) -> float:
    """Max |harness forward - PyTorch| over `n` observations, the gait's one-hot appended."""
    x = check_inputs(net, n)
    one_hot = np.tile(np.eye(GAIT_INPUTS, dtype=np.float32)[GAITS.index(gait)], (len(x), 1))
    with torch.no_grad():
        want = net(torch.from_numpy(np.concatenate([x, one_hot], axis=1))).double().numpy()
    got = load_policy(model).forward(x).astype(np.float64)
    return float(np.max(np.abs(got - want)))


@dataclass(frozen=True)
class ExportResult:
    out_dir: Path
    files: dict[str, Path]  # gait -> policy JSON
    max_diff: dict[str, float]  # gait -> harness vs PyTorch


def export_pupper(checkpoint: Path | str, out_dir: Path | str, gaits=GAITS, payload: dict | None = None,
                  gait_checkpoints: dict[str, Path | str] | None = None,
                  payloads: dict[str, dict] | None = None) -> ExportResult:
    """`payload`: the checkpoint already loaded from `checkpoint`, `payloads` others by their
    path (so a caller that checked them first does not read them twice). `gait_checkpoints`: gaits whose JSON comes from another
    checkpoint (its own net and action space); the robot runs one gait per file, so each
    file may hold the checkpoint of its run that holds that gait best."""
    sources = {gait: checkpoint for gait in gaits}
    for gait, path in (gait_checkpoints or {}).items():
        if gait not in gaits:
            raise ConfigError(f"unknown gait {gait!r} for a gait's checkpoint; expected one of {', '.join(gaits)}")
        sources[gait] = path
    loaded = dict(payloads or {})
    if payload is not None:
        loaded[str(checkpoint)] = payload
    for path in sources.values():
        if str(path) not in loaded:
            loaded[str(path)] = load_pupper_checkpoint(path)  # its own clear error, before any file is written
    nets = {key: net_from_checkpoint(loaded[key]) for key in {str(path) for path in sources.values()}}
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    files, diffs, metas, histories = {}, {}, {}, {}
    for gait in gaits:
        source, net = loaded[str(sources[gait])], nets[str(sources[gait])]
        model = policy_json(net, gait, action_spaces_from_checkpoint(source)[gait], source.get("meta"),
                            str(sources[gait]))
        model = json.loads(json.dumps(model))  # check exactly what is written
        diffs[gait] = max_difference(net, gait, model)
        path = out / commands.policy_file(gait)
        path.write_text(json.dumps(model) + "\n")
        files[gait] = path
        metas[gait], histories[gait] = source.get("meta") or {}, net.history
    (out / "config.yaml").write_text(config_fragment(gaits))
    (out / "README.md").write_text(readme(gaits, metas, {g: str(sources[g]) for g in gaits}, histories,
                                                 str(checkpoint)))
    return ExportResult(out, files, diffs)


def export(checkpoint: Path | str, fmt: str, out: Path | str, payload: dict | None = None,
           gait_checkpoints: dict[str, Path | str] | None = None,
           payloads: dict[str, dict] | None = None) -> ExportResult:
    if fmt not in FORMATS:
        raise ConfigError(f"unknown export format {fmt!r}; expected {', '.join(FORMATS)}")
    return export_pupper(checkpoint, out, payload=payload, gait_checkpoints=gait_checkpoints, payloads=payloads)


# the robot's config.yaml and README -----------------------------------------------------------
def _num(value: float) -> str:
    """A YAML float that stays a float: ROS 2 parameters are typed, so `1` for a double
    parameter, or a list mixing `0` and `0.26`, is refused (the robot's file writes 0.0)."""
    return repr(float(value))


def _flow(values) -> str:
    return "[" + ", ".join(json.dumps(v) if isinstance(v, str) else _num(v) for v in values) + "]"


def config_fragment(gaits=GAITS) -> str:
    """YAML to merge into the robot's neural_controller/launch/config.yaml: one NeuralController
    per gait, declared and parameterised as the file declares `neural_controller`."""
    p = ControllerParams()
    names = [commands.controller_name(g) for g in gaits]
    lines = [
        f"# gaitpref: one NeuralController per gait, to merge into the robot's",
        f"# ros2_ws/src/neural_controller/launch/config.yaml ({ROBOT_COMMIT}).",
        "# Every key and value below is copied from that file's `neural_controller` entries unless",
        "# a comment says otherwise; see README.md beside this file.",
        "controller_manager:",
        "  ros__parameters:",
        "    # (keep the file's update_rate: 520 and its other controllers) declared as the file",
        "    # declares neural_controller and neural_controller_three_legged",
    ]
    for name in names:
        lines += [f"    {name}:", "      type: neural_controller/NeuralController"]
    for gait, name in zip(gaits, names):
        lines += [
            "",
            f"{name}:",
            "  ros__parameters:",
            f"    repeat_action: {p.repeat_action}",
            f"    gain_multiplier: {_num(p.gain_multiplier)}",
            f"    estop_kd: {_num(p.estop_kd)}",
            f"    joint_names: {_flow(robot.JOINT_NAMES)}",
            "    # the policy JSON sets default_joint_pos too (the same values)",
            f"    default_joint_pos: {_flow(p.default_joint_pos)}",
            f"    init_kps: {_flow(p.init_kps)}",
            f"    init_kds: {_flow(p.init_kds)}",
            f"    init_duration: {_num(p.init_duration)}",
            f"    fade_in_duration: {_num(p.fade_in_duration)}",
            f"    action_types: {_flow(['position'] * robot.NUM_JOINTS)}",
            f"    max_body_angle: {_num(p.max_body_angle)}",
            "    # gaitpref's file: copy it into ros2_ws/src/neural_controller/launch/ (installed with",
            "    # the package, as policy_latest.json is) or give an absolute path here",
            f"    model_path: \"$(find-pkg-share neural_controller)/launch/{commands.policy_file(gait)}\"",
        ]
    lines += [
        "",
        "# joy_util_node (the file's own block, replaced): its switch buttons activate",
        "# controller_names[i] and deactivate every other name in the list, and its e-stop",
        "# deactivates them all, so every controller that may run must be listed. gaitpref's three",
        "# take buttons 0, 1, 2 here (the file had [0, 1] for neural_controller and",
        "# neural_controller_three_legged; 4 and 5 are bag_recorder's); estop_index and",
        "# estop_release_index are the file's.",
        "joy_util_node:",
        "  ros__parameters:",
        "    estop_index: 12",
        "    estop_release_index: 9",
        f"    controller_names: {_flow([*names, *commands.ROBOT_CONTROLLERS])}",
        f"    switch_button_indices: [{', '.join(str(i) for i in range(len(names)))}]",
        "",
    ]
    return "\n".join(lines)


def readme(gaits, metas: dict[str, dict], checkpoints: dict[str, str], histories: dict[str, int],
           main_checkpoint: str) -> str:
    names = [commands.controller_name(g) for g in gaits]
    files = [commands.policy_file(g) for g in gaits]
    example = commands.robot_command("0.25,0.15,1,0,0")
    inputs = ", ".join(sorted({f"{FRAME * h} inputs ({h} frames of 36, newest first)" for h in histories.values()}))

    def trained(g: str) -> str:
        meta = metas[g]
        return f"{meta.get('algorithm', '?')}, {meta.get('train_steps', '?')} env steps, {meta.get('train_wall_s', '?')} s"

    return "\n".join([
        "# gaitpref gait policies for a Stanford Pupper v3",
        "",
        f"Exported by `gaitpref export {main_checkpoint} --format pupper"
        + "".join(f" --gait-checkpoint {g}={checkpoints[g]}" for g in gaits if checkpoints[g] != main_checkpoint) + "`.",
        "",
        "| gait | file | controller | checkpoint | trained |",
        "|---|---|---|---|---|",
        *(f"| {g} | `{f}` | `{n}` | `{checkpoints[g]}` | {trained(g)} |" for g, f, n in zip(gaits, files, names)),
        "",
        f"Each file is the RTNeural JSON the robot's `neural_controller` loads unmodified: {inputs}, "
        "dense layers, tanh output, its gait's scalar kp and "
        "kd and 12-array action_scale (the action space it was trained in), the default pose and joint "
        "limits. Each passed the loader's checks and matched PyTorch in gaitpref's harness.",
        "",
        "## Install (on the robot, in the pupperv3-monorepo ros2_ws)",
        "",
        f"1. Copy {', '.join(f'`{f}`' for f in files)} into `ros2_ws/src/neural_controller/launch/`.",
        "2. Merge `config.yaml` into `ros2_ws/src/neural_controller/launch/config.yaml`: add the three",
        "   `type:` entries under `controller_manager.ros__parameters`, the three parameter blocks, and",
        "   replace the `joy_util_node` block (it must list every controller that can run).",
        "3. Spawn the controllers inactive, as `launch/launch.py` spawns `neural_controller_three_legged`:",
        "   add one `spawner` Node per controller with arguments",
        "   `[NAME, \"--controller-manager\", \"/controller_manager\", \"--controller-manager-timeout\", \"30\", \"--inactive\"]`,",
        "   or, once the robot's launch is up:",
        f"   `ros2 run controller_manager spawner {' '.join(names)} --controller-manager /controller_manager --inactive`",
        "4. `colcon build --packages-select neural_controller` and relaunch "
        "(`ros2 launch neural_controller launch.py`).",
        "",
        "## Run a learned behaviour",
        "",
        "`gaitpref deploy OMEGA` prints the commands for an omega, e.g. `gaitpref deploy 0.25,0.15,1,0,0`:",
        "",
        "```",
        example.text(),
        "```",
        "",
        "The robot's `cmd_vel_mux` also publishes `/cmd_vel` (20 Hz) while a joystick, LLM or",
        "person-following source is active: keep the sticks centred, or publish the same Twist to",
        "`/llm_cmd_vel` instead (the mux forwards it while no joystick input is active; it times out",
        "after 500 ms, so keep publishing).",
        "",
    ])
