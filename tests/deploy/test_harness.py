"""The robot harness: neural_controller's loop as its source states it (frames, history
newest first, fade-in, last action, clamp, startup move, rate, latency), and the robot's own
published policy walking in our model through it."""

import numpy as np
import pytest

from deploy_helpers import policy_doc
from gaitpref.deploy.commands import robot_command
from gaitpref.deploy.harness import (NO_LATENCY, ControllerLoop, HarnessConfig, HarnessError, Latency,
                                     json_runner, run)
from gaitpref.deploy.policy_json import load_policy
from gaitpref.policies import pupper
from gaitpref.robot import model as robot
from gaitpref.rollout import summarize
from gaitpref.robot import kinematics as kin
from gaitpref.sim.record import META_KEYS, STEP_KEYS
from gaitpref.sim.vec_env import EnvConfig
from gaitpref.task.omega import Omega

QPOS, QVEL = slice(1, 20), slice(20, 38)


def loop_for(doc, omegas=(Omega.make(0.25, 0.15, "trot"),), latency=NO_LATENCY, **env):
    policy = load_policy(doc)
    cfg = HarnessConfig(latency=latency, env=EnvConfig(episode_seconds=1e9, compute_reward=False, **env))
    return ControllerLoop([policy] * len(omegas), [robot_command(o) for o in omegas], cfg, seed=0)


def expected_frame(state, omega, default):
    """What neural_controller writes into slots 0..23 (neural_controller.cpp update())."""
    quat, gyro = state[:, QPOS][:, 3:7], state[:, QVEL][:, 3:6]
    gravity = kin.gravity_in_base(quat)
    command = np.tile([omega.velocity, 0.0, 0.0], (len(state), 1))
    up = np.tile([np.sin(omega.pitch), 0.0, np.cos(omega.pitch)], (len(state), 1))
    return np.concatenate([gyro, gravity, command, up, state[:, QPOS][:, 7:] - default], axis=1)


def test_rate_and_timestep():
    loop = loop_for(policy_doc())
    assert loop.policy_dt == pytest.approx(1 / 52) and loop.physics_dt == pytest.approx(1 / 260)
    assert loop.base_model.opt.timestep == pytest.approx(1 / 260)
    loop.startup()
    assert loop.first_tick == 520  # the first 520 Hz tick at init_duration 1.0 s
    assert loop.state[0, 0] == pytest.approx(1.0)
    loop.close()


def test_observation_history_fade_and_last_action_as_the_robot_builds_them():
    omega = Omega.make(0.25, 0.15, "trot")
    doc = policy_doc(history=3)
    loop = loop_for(doc, [omega])
    policy = loop.policies[0]
    h = 3
    # the initial buffer: zeros, gravity z = -1 in every frame; the training side agrees
    want0 = np.zeros(36 * h)
    want0[5::36] = -1
    np.testing.assert_array_equal(loop.obs[0], want0)
    np.testing.assert_array_equal(pupper.empty_history(1, h).reshape(-1), want0)
    loop.startup()
    prev_u = np.zeros(12)
    for m in range(4):
        before = loop.obs[0].copy()
        state = loop.state.copy()
        loop.policy_tick(m)
        fade = min(m / 52, 1.0)  # 10 ticks of 1/520 s per policy tick, fade_in_duration 1 s
        inp = before.copy()
        inp[:24] = expected_frame(state, omega, robot.DEFAULT_POSE)[0]
        u = policy.forward(np.clip(inp, -100, 100))[0]
        after = loop.obs[0]
        # rotated right by 36: this tick's input is frames 1.. now, the oldest frame dropped
        np.testing.assert_allclose(after[36:], inp[:-36], atol=1e-6)
        # the newest frame's last-action slots: this output times the fade-in
        np.testing.assert_allclose(after[24:36], fade * u, atol=1e-6)
        # the frame seen this tick carried last tick's u x fade
        np.testing.assert_allclose(inp[24:36], prev_u, atol=1e-6)
        target = np.clip(robot.DEFAULT_POSE + fade * 0.75 * u, policy.lower, policy.upper)
        np.testing.assert_allclose(loop.applied[0], target, atol=1e-6)
        prev_u = fade * u
    loop.close()


def test_harness_frame_equals_the_training_policys_frame():
    """PupperPolicy (what the lead trains) and the harness (what the robot runs) build the same
    36 floats from the same state."""
    omegas = [Omega.make(0.25, 0.15, "trot"), Omega.make(-0.5, -0.3, "bound")]
    loop = loop_for(policy_doc(history=1), omegas)
    loop.startup()
    for m in range(3):
        state, last = loop.state.copy(), np.stack([o[24:36] for o in loop.obs])
        loop.policy_tick(m)
        obs = {"base_ang_vel": state[:, QVEL][:, 3:6], "gravity": kin.gravity_in_base(state[:, QPOS][:, 3:7]),
               "joint_pos": state[:, QPOS][:, 7:]}
        train = pupper.robot_frames(obs, np.stack([o.to_array() for o in omegas]), last)
        harness = np.stack([o for o in loop.obs])  # H = 1: the rotation leaves the frame in place
        np.testing.assert_allclose(harness[:, :24], train[:, :24], atol=1e-6)
    loop.close()


def test_startup_moves_to_the_default_pose_at_init_gains():
    loop = loop_for(policy_doc(), init_noise=0.15)
    start = loop.joint_pos().copy()
    assert np.abs(start - robot.DEFAULT_POSE).max() > 0.15
    loop.startup()
    np.testing.assert_allclose(loop.gains[0, 0], 7.5)  # init_kps
    np.testing.assert_allclose(loop.gains[0, 1], 0.25)
    assert np.abs(loop.joint_pos() - robot.DEFAULT_POSE).max() < 0.1
    np.testing.assert_allclose(loop.target[0], robot.DEFAULT_POSE, atol=0.01)  # the last interpolated target
    loop.policy_tick(0)
    np.testing.assert_allclose(loop.gains[0, 0], 5.0)  # the JSON's kp from the first policy tick
    loop.close()


def test_targets_clamp_to_the_json_limits_and_the_boards_soft_limits():
    lower, upper = robot.joint_limits()
    narrow_upper = (robot.DEFAULT_POSE + 0.2).tolist()
    loop = loop_for(policy_doc(out_bias=10.0, joint_upper_limits=narrow_upper))  # u = +1 on every joint
    loop.startup()
    for m in range(60):  # past the fade-in
        loop.policy_tick(m)
    np.testing.assert_allclose(loop.applied[0], np.minimum(robot.DEFAULT_POSE + 0.2, upper - 0.1))
    loop.close()
    loop = loop_for(policy_doc(out_bias=-10.0, action_scale=5.0))  # far below the ranges
    loop.startup()
    for m in range(60):
        loop.policy_tick(m)
    np.testing.assert_allclose(loop.applied[0], lower + 0.1)  # the board's soft limits
    loop.close()


def test_action_latency_holds_the_previous_target():
    loop = loop_for(policy_doc(), latency=Latency(action=1.0, imu=0.0))
    loop.startup()
    previous = loop.target.copy()
    for m in range(5):
        loop.policy_tick(m)
        np.testing.assert_array_equal(loop.applied, previous)
        previous = loop.target.copy()
    loop.close()


def test_nan_in_the_observation_is_an_error():
    loop = loop_for(policy_doc())
    loop.startup()
    loop.state[0, QPOS.start + 9] = np.nan
    with pytest.raises(HarnessError, match="NaN"):
        loop.policy_tick(0)
    loop.close()


def test_records_have_the_sim_record_keys_from_after_the_fade_in():
    omegas = [Omega.make(0.0, 0.0, "trot")]
    standing = load_policy(policy_doc(out_bias=0.0))  # u = 0: holds the default pose
    rec = run([standing], [robot_command(o) for o in omegas], 1.0, HarnessConfig(), seed=0)[0]
    assert set(STEP_KEYS) | set(META_KEYS) <= set(rec) and not rec["fell"]
    assert len({len(rec[k]) for k in STEP_KEYS}) == 1 and len(rec["time"]) == 52
    assert rec["dt"] == pytest.approx(1 / 52)
    assert rec["time"][0] == pytest.approx(2.0, abs=0.04)  # init 1 s + fade 1 s
    assert summarize(rec, omegas[0])["seconds"] == pytest.approx(1.0, abs=0.02)


def test_published_policy_walks_forward_without_falling(published):
    """The robot's own trot policy, through the harness with the training's latency, in our
    model: it walks at about the commanded speed, straight, trotting, on two seeds."""
    omegas = [Omega.make(0.25, 0.0, "trot"), Omega.make(0.5, 0.0, "trot")]
    runner = json_runner({"trot": published}, Latency())
    for seed in (0, 1):
        for omega, rec in zip(omegas, runner(omegas, 4.0, seed, EnvConfig(episode_seconds=1e9))):
            s = summarize(rec, omega)
            assert not s["fell"]
            assert omega.velocity * 0.75 < s["mean_velocity"] < omega.velocity * 1.4, s["mean_velocity"]
            assert abs(s["yaw_rate"]) < 0.05
            c = rec["contacts"]
            assert np.mean(c[:, 0] == c[:, 3]) > 0.75 and np.mean(c[:, 1] == c[:, 2]) > 0.75  # diagonal pairs
