"""`gaitpref export --format pupper`: a PupperNet checkpoint becomes one policy JSON per gait
that passes the robot loader's checks and runs, in the harness's numpy forward pass, exactly
PyTorch's net for that gait (a normalising linear layer first, the gait one-hot folded into the next)."""

import json

import numpy as np
import pytest
import torch
import yaml

from gaitpref.cli.main import main
from gaitpref.deploy.policy_json import load_policy
from gaitpref.policies.pupper import PupperNet, save_pupper_checkpoint
from gaitpref.robot import model as robot
from gaitpref.task.omega import GAITS
from gaitpref.train.export import export_pupper, folded_layers

META = {"algorithm": "dagger", "train_steps": 1234, "train_wall_s": 5.6, "train_command": "gaitpref train ..."}


@pytest.fixture(scope="module")
def net_checkpoint(tmp_path_factory):
    """A random PupperNet whose normalisation matters (mean and std far from 0 and 1, the gait
    inputs included), saved in the project's checkpoint format."""
    torch.manual_seed(0)
    net = PupperNet(history=4, hidden=(32, 24))
    with torch.no_grad():
        net.obs_mean.uniform_(-1, 1)
        net.obs_std.uniform_(0.1, 3)
        for lin in net.linear_layers():
            lin.weight.mul_(2.0)
    path = tmp_path_factory.mktemp("ckpt") / "policy.pt"
    save_pupper_checkpoint(path, net, META)
    return net.eval(), path


def _inputs(net, n=200, seed=1):
    rng = np.random.default_rng(seed)
    d = 36 * net.history
    mean, std = net.obs_mean.numpy()[:d], net.obs_std.numpy()[:d]
    return (mean + std * rng.normal(0, 2, (n, d))).astype(np.float32)


def test_each_gait_matches_pytorch_through_the_harness_forward(net_checkpoint, tmp_path):
    net, path = net_checkpoint
    result = export_pupper(path, tmp_path / "out")
    assert set(result.files) == set(GAITS) and max(result.max_diff.values()) < 1e-5
    x = _inputs(net)
    outputs = {}
    for g, gait in enumerate(GAITS):
        policy = load_policy(result.files[gait])  # every loader check
        one_hot = np.tile(np.eye(3, dtype=np.float32)[g], (len(x), 1))
        with torch.no_grad():
            want = net(torch.from_numpy(np.concatenate([x, one_hot], axis=1))).numpy()
        np.testing.assert_allclose(policy.forward(x), want, atol=1e-5)
        outputs[gait] = want
    # the gait input really matters in this net, so folding it into the bias is tested
    assert np.abs(outputs["trot"] - outputs["bound"]).max() > 0.05


def test_fold_is_the_formula(net_checkpoint):
    net, _ = net_checkpoint
    lin = net.linear_layers()[0]
    w, b = lin.weight.detach().double().numpy(), lin.bias.detach().double().numpy()
    mean, scale = net.obs_mean.double().numpy(), net.obs_std.double().numpy() + net.eps
    d = 144
    normalise, first = folded_layers(net, "pace")[:2]
    kernel, bias = (np.array(v) for v in normalise["weights"])
    assert normalise["activation"] == "" and kernel.shape == (144, 144)  # linear, [in][out]
    np.testing.assert_allclose(kernel, np.diag(1 / scale[:d]), rtol=1e-6)
    np.testing.assert_allclose(bias, -mean[:d] / scale[:d], rtol=1e-6)
    kernel, bias = (np.array(v) for v in first["weights"])
    assert kernel.shape == (144, 32)
    np.testing.assert_allclose(kernel, w[:, :d].T, rtol=1e-6)
    c = np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(bias, b + w[:, d:] @ ((c - mean[d:]) / scale[d:]), rtol=1e-5, atol=1e-5)


def test_exported_json_holds_the_robot_figures(net_checkpoint, tmp_path):
    _, path = net_checkpoint
    result = export_pupper(path, tmp_path / "out")
    doc = json.loads(result.files["trot"].read_text())
    assert doc["in_shape"] == [None, 144] and doc["observation_history"] == 4 and doc["use_imu"] is True
    # the checkpoint's action space for each gait: scalar gains, a 12-array scale, as the loader reads them
    from gaitpref.deploy.policy_json import load_policy
    from gaitpref.policies.action_space import ACTION_SPACES

    for gait in GAITS:
        gait_doc = json.loads(result.files[gait].read_text())
        space = ACTION_SPACES[gait]
        assert gait_doc["kp"] == space.kp and gait_doc["kd"] == space.kd
        assert gait_doc["action_scale"] == list(space.scale)
        np.testing.assert_array_equal(load_policy(gait_doc).action_scales, space.scale)
    assert ACTION_SPACES["trot"].scale != ACTION_SPACES["bound"].scale  # really per policy
    lower, upper = robot.joint_limits()
    np.testing.assert_allclose(doc["default_joint_pos"], robot.DEFAULT_POSE)
    np.testing.assert_allclose(doc["joint_lower_limits"], lower)
    np.testing.assert_allclose(doc["joint_upper_limits"], upper)
    assert [layer["activation"] for layer in doc["layers"]] == ["", "elu", "elu", "tanh"]
    assert [layer["shape"] for layer in doc["layers"]] == [[None, 144], [None, 32], [None, 24], [None, 12]]
    assert doc["gaitpref"]["gait"] == "trot" and doc["gaitpref"]["train_steps"] == 1234
    assert "NaN" not in result.files["trot"].read_text()


def test_config_fragment_declares_three_typed_controllers(net_checkpoint, tmp_path):
    _, path = net_checkpoint
    out = export_pupper(path, tmp_path / "out").out_dir
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    names = [f"neural_controller_{g}" for g in GAITS]
    for name, gait in zip(names, GAITS):
        assert cfg["controller_manager"]["ros__parameters"][name] == {"type": "neural_controller/NeuralController"}
        params = cfg[name]["ros__parameters"]
        assert params["model_path"].endswith(f"/launch/policy_{gait}.json")
        assert params["repeat_action"] == 10 and params["joint_names"] == list(robot.JOINT_NAMES)
        # ROS 2 parameters are typed: doubles must be written as floats, lists of one type
        for key in ("gain_multiplier", "estop_kd", "init_duration", "fade_in_duration", "max_body_angle"):
            assert isinstance(params[key], float), key
        for key in ("default_joint_pos", "init_kps", "init_kds"):
            assert len(params[key]) == 12 and all(isinstance(v, float) for v in params[key]), key
        assert params["init_duration"] == 1.0 and params["init_kps"] == [7.5] * 12
    joy = cfg["joy_util_node"]["ros__parameters"]
    assert joy["controller_names"][:3] == names and "neural_controller" in joy["controller_names"]
    assert joy["switch_button_indices"] == [0, 1, 2]
    readme = (out / "README.md").read_text()
    assert "spawner" in readme and "policy_trot.json" in readme and "switch_controllers" in readme


def test_export_cli(capsys, net_checkpoint, tmp_path):
    _, path = net_checkpoint
    assert main(["export", str(path), "--format", "pupper", "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert out.count("passes the robot loader's checks") == 3 and "max abs diff" in out
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "README.md", "config.yaml", "policy_bound.json", "policy_pace.json", "policy_trot.json"]


@pytest.mark.parametrize("content,fragment", [
    (None, "does not exist"),
    ("junk", "not readable"),
    ({"format": "gaitpref-policy/1"}, "is not a gaitpref-pupper-policy/1 checkpoint"),
])
def test_export_cli_refuses_what_is_not_a_pupper_checkpoint(capsys, tmp_path, content, fragment):
    path = tmp_path / "ckpt.pt"
    if isinstance(content, str):
        path.write_text(content)
    elif content is not None:
        torch.save(content, path)
    assert main(["export", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err


def test_eval_policy_on_exported_json_in_the_harness(capsys, net_checkpoint, tmp_path):
    _, path = net_checkpoint
    export_pupper(path, tmp_path / "out")
    assert main(["eval-policy", "--pupper-json", str(tmp_path / "out"), "--gaits", "trot,bound",
                 "--conditions", "nominal", "--random", "0", "--seconds", "1", "--seeds", "0,1",
                 "--latency", "off"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert "robot harness" in out[0] and "seeds 0,1" in out[0]
    assert out[1].split() == ["condition", "set", "gait", "n", "vel_err", "pitch_err", "gait_match", "margin",
                              "yaw", "fall_rate"]
    assert any(line.split()[:4] == ["nominal", "grid", "trot", "30"] for line in out)  # 15 omegas x 2 seeds
    assert out[-1].startswith("vel_err=") and " yaw=" in out[-1] and "fall_rate=" in out[-1]


def test_a_trained_net_exports_within_1e5_of_pytorch(tmp_path):
    """The committed DAgger student (training/dagger2): its inputs' means are large against
    their spreads, where folding the normalisation into the first layer ran 1.7e-5 off PyTorch
    in the robot's float32; its own linear layer keeps the exported forward within 1e-5."""
    from pathlib import Path

    checkpoint = Path(__file__).resolve().parents[2] / "training" / "dagger2" / "latest.pt"
    result = export_pupper(checkpoint, tmp_path / "out")
    assert set(result.max_diff) == {"trot", "pace", "bound"}
    assert max(result.max_diff.values()) < 5e-6, result.max_diff


def test_a_gait_from_another_checkpoint(capsys, net_checkpoint, tmp_path):
    """`--gait-checkpoint bound=OTHER`: the bound's JSON is the other net (its forward, its
    history), the trot's and pace's the main one; the README names both sources."""
    net, path = net_checkpoint
    torch.manual_seed(5)
    other = PupperNet(history=3, hidden=(16,))
    other_path = tmp_path / "other.pt"
    save_pupper_checkpoint(other_path, other.eval(), META)
    out = tmp_path / "out"
    assert main(["export", str(path), "--gait-checkpoint", f"bound={other_path}", "--out", str(out)]) == 0
    assert capsys.readouterr().out.count("passes the robot loader's checks") == 3
    for gait, want_net in (("trot", net), ("bound", other)):
        policy = load_policy(out / f"policy_{gait}.json")
        x = _inputs(want_net, n=50)
        one_hot = np.tile(np.eye(3, dtype=np.float32)[GAITS.index(gait)], (len(x), 1))
        with torch.no_grad():
            want = want_net(torch.from_numpy(np.concatenate([x, one_hot], axis=1))).numpy()
        np.testing.assert_allclose(policy.forward(x), want, atol=1e-5)
    saved = json.loads((out / "policy_bound.json").read_text())
    assert saved["observation_history"] == 3 and saved["gaitpref"]["checkpoint"] == str(other_path)
    readme = (out / "README.md").read_text()
    assert f"--gait-checkpoint bound={other_path}" in readme and str(path) in readme


@pytest.mark.parametrize("spec,fragment", [
    ("bound", "must be GAIT=CHECKPOINT"),
    ("gallop=x.pt", "unknown gait 'gallop'"),
    ("bound=missing.pt", "does not exist"),
])
def test_a_bad_gait_checkpoint_is_refused_before_any_file(capsys, net_checkpoint, tmp_path, spec, fragment):
    _, path = net_checkpoint
    assert main(["export", str(path), "--gait-checkpoint", spec, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
    assert not (tmp_path / "out").exists()
