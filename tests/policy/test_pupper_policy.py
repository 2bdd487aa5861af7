"""The robot-format policy: the frames, history and actions the robot's neural_controller
builds (shared/reference/pupper-v3.md sections 4.2-4.4), through the Policy interface."""

import numpy as np
import pytest
import torch

from gaitpref.errors import ConfigError
from gaitpref.policies import pupper
from gaitpref.policies.action_space import ACTION_SPACES
from gaitpref.robot import model as robot
from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
from gaitpref.robot import kinematics as kin
from gaitpref.task.omega import Omega


def _observation(n=2, tilt=0.0):
    quat = np.tile([np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0], (n, 1))  # about +y: nose down
    return {"time": np.zeros(n), "base_quat": quat, "gravity": kin.gravity_in_base(quat),
            "base_ang_vel": np.tile([0.1, -0.2, 0.3], (n, 1)), "joint_pos": np.tile(robot.DEFAULT_POSE + 0.05, (n, 1))}


def test_frame_layout_and_the_pitch_command_sign():
    omega = np.array([[0.3, 0.2, 1, 0, 0], [-0.1, -0.2, 0, 0, 1]])
    last = np.full((2, 12), 0.5)
    frame = pupper.robot_frames(_observation(), omega, last)
    assert frame.shape == (2, 36)
    np.testing.assert_allclose(frame[:, 0:3], [[0.1, -0.2, 0.3]] * 2)
    np.testing.assert_allclose(frame[:, 3:6], [[0, 0, -1]] * 2, atol=1e-12)
    np.testing.assert_allclose(frame[:, 6:9], [[0.3, 0, 0], [-0.1, 0, 0]])
    # nose-up pitch p: the desired world z in the body frame is (sin p, 0, cos p), + x for + p
    np.testing.assert_allclose(frame[0, 9:12], [np.sin(0.2), 0, np.cos(0.2)])
    assert frame[1, 9] < 0
    np.testing.assert_allclose(frame[:, 12:24], 0.05)
    np.testing.assert_allclose(frame[:, 24:36], 0.5)


def test_a_body_pitched_as_commanded_sees_gravity_opposite_the_desired_up():
    """Nose up by p (a rotation about +y by -p): the measured gravity is minus the desired up."""
    p = 0.25
    frame = pupper.robot_frames(_observation(1, tilt=-p), np.array([[0, p, 1, 0, 0]]), np.zeros((1, 12)))
    assert kin.pitch(_observation(1, tilt=-p)["base_quat"])[0] == pytest.approx(p)
    np.testing.assert_allclose(frame[0, 3:6], -frame[0, 9:12], atol=1e-12)


def test_history_is_newest_first_from_the_robots_initial_buffer():
    buf = pupper.empty_history(1, 3)
    assert np.all(buf[:, :, 5] == -1) and np.count_nonzero(buf) == 3
    a, b = np.full((1, 36), 1.0), np.full((1, 36), 2.0)
    buf = pupper.push_frame(pupper.push_frame(buf, a), b)
    np.testing.assert_allclose(buf[0, 0], 2.0)
    np.testing.assert_allclose(buf[0, 1], 1.0)
    assert buf[0, 2, 5] == -1
    x = pupper.network_input(buf, np.array([[0, 0, 0, 0, 1]]))
    assert x.shape == (1, 36 * 3 + 3) and x.dtype == np.float32
    np.testing.assert_allclose(x[0, :36], 2.0)
    np.testing.assert_allclose(x[0, -3:], [0, 0, 1])


def test_policy_output_is_tanh_scaled_clamped_and_history_resets_per_episode():
    net = pupper.PupperNet(history=2, hidden=(8,))
    with torch.no_grad():
        net.mlp[-1].bias.fill_(50.0)  # saturate: u -> 1
    policy = pupper.PupperPolicy(net)
    omega = np.array([[0.2, 0.0, 1, 0, 0]] * 2)
    obs = {**_observation(), "time": np.zeros(2)}
    targets = policy.act(obs, omega)
    lower, upper = robot.joint_limits()
    trot_scale = np.array(ACTION_SPACES["trot"].scale)  # the gait's own action space
    np.testing.assert_allclose(targets, np.tile(np.clip(robot.DEFAULT_POSE + trot_scale, lower, upper), (2, 1)), atol=1e-6)
    bound = policy.act({**obs, "time": np.zeros(2)}, np.array([[0.2, 0.0, 0, 0, 1]] * 2))
    np.testing.assert_allclose(bound[0], np.clip(robot.DEFAULT_POSE + np.array(ACTION_SPACES["bound"].scale), lower, upper),
                               atol=1e-6)
    policy.act(obs, omega)
    policy.act({**obs, "time": np.full(2, 0.02)}, omega)
    assert np.abs(policy._history[:, 0, 24:]).min() == pytest.approx(1.0, abs=1e-6)  # last u seen
    policy.act({**obs, "time": np.array([0.0, 0.04])}, omega)  # robot 0 starts a new episode
    assert np.abs(policy._history[0, 0, 24:]).max() == 0.0 and policy._history[0, 1, 5] == -1
    assert np.abs(policy._history[1, 0, 24:]).max() > 0.99


def test_checkpoint_round_trip_and_rollouts(tmp_path):
    net = pupper.PupperNet(history=3, hidden=(16, 8))
    pupper.save_pupper_checkpoint(tmp_path / "p.pt", net, {"train_steps": 5})
    loaded = pupper.PupperPolicy.load(tmp_path / "p.pt")
    assert loaded.spaces == ACTION_SPACES  # the action spaces travel with the weights
    x = torch.randn(4, net.input_dim)
    assert torch.equal(loaded.net(x), net(x))
    omegas = [Omega.make(0.25, 0.0, "trot"), Omega.make(0.0, 0.15, "bound")]
    for omega, rec in zip(omegas, rollout_batch(omegas, RolloutSpec(seconds=1.0), policy=loaded)):
        assert rec["action"].shape[1] == 12 and np.all(np.isfinite(rec["action"]))
        assert set(summarize(rec, omega)["gait_match"]) == {"trot", "pace", "bound"}


def test_bad_checkpoints_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        pupper.PupperPolicy.load(tmp_path / "nope.pt")
    (tmp_path / "junk.pt").write_text("not a checkpoint")
    with pytest.raises(ConfigError, match="not readable"):
        pupper.PupperPolicy.load(tmp_path / "junk.pt")
    torch.save({"format": "other"}, tmp_path / "other.pt")
    with pytest.raises(ConfigError, match="not a gaitpref-pupper-policy"):
        pupper.PupperPolicy.load(tmp_path / "other.pt")
