"""Training the robot-format policy: the environment the robot sees, DAgger from the gait
controller, PPO from a DAgger student, checkpoints and resuming."""

import math

import numpy as np
import pytest
import torch

from gaitpref.policies.controller import GaitController
from gaitpref.policies.pupper import FRAME, PupperPolicy, load_pupper_checkpoint
from gaitpref.task.gaits import PATTERNS, gait_match
from gaitpref.train.config import EnvSettings, TrainConfig
from gaitpref.train.env import PRIVILEGED_DIM, PupperTrainEnv
from gaitpref.train.runner import make_trainer, saved_config
from gaitpref.sim.vec_env import Randomisation


def test_observations_actions_and_same_step_resets(tiny_config):
    cfg = tiny_config.replace(env=EnvSettings(episode_seconds=0.1, push_interval_s=0.0, obs_noise=0.0,
                                              imu_latency_p=0.0, randomisation=Randomisation(),
                                              omega_resample_s=0.0))
    env = PupperTrainEnv(cfg)
    try:
        obs = env.get_observations()
        h = cfg.policy.history
        assert obs["actor"].shape == (8, FRAME * h + 3) and obs["actor"].dtype == torch.float32
        assert obs["critic"].shape == (8, FRAME * h + 3 + PRIVILEGED_DIM)
        # the robot's initial buffer with the first frame at the front; the command in it
        x = obs["actor"].numpy()
        np.testing.assert_allclose(x[:, 6], env.omega[:, 0], atol=1e-6)
        np.testing.assert_allclose(x[:, 36 + 5], -1.0)  # an initial frame
        # pre-tanh actions: u = tanh(z) reaches the last-action slot and the targets
        z = torch.full((8, 12), 0.5)
        obs, rew, dones, extras = env.step(z)
        np.testing.assert_allclose(obs["actor"].numpy()[:, 24:36], np.tanh(0.5), atol=1e-6)
        assert torch.isfinite(rew).all() and env.episode_length_buf.tolist() == [1] * 8
        np.testing.assert_allclose(env.teacher_targets(), GaitController(control_dt=env.dt).act(env._obs, env.omega), atol=1e-12)
        for _ in range(4):
            obs, rew, dones, extras = env.step(torch.zeros(8, 12))
        # 0.1 s episodes end at step 5: reset in the same step, history and last action fresh
        assert dones.tolist() == [1.0] * 8 and extras["time_outs"].tolist() == [1.0] * 8
        assert env.episode_length_buf.tolist() == [0] * 8 and np.all(env._obs["time"] == 0)
        x = obs["actor"].numpy()
        np.testing.assert_allclose(x[:, 24:36], 0.0)
        np.testing.assert_allclose(x[:, 36 + 5], -1.0)
    finally:
        env.close()


def test_noise_and_imu_latency_reach_the_actor_only():
    cfg = TrainConfig(num_envs=16, env=EnvSettings(imu_latency_p=1.0, push_interval_s=0.0))
    env = PupperTrainEnv(cfg)
    try:
        x = env.actor_input()
        clean = np.concatenate([env._obs["base_ang_vel"], env._obs["gravity"]], axis=1)
        for _ in range(3):
            env.step_u(np.zeros((16, 12)))
            previous, clean = clean, np.concatenate([env._obs["base_ang_vel"], env._obs["gravity"]], axis=1)
        x = env.actor_input()
        # one step late, then +-0.1 / +-0.05 of noise (gravity re-normalised)
        assert np.abs(x[:, 0:3] - previous[:, 0:3]).max() <= 0.1 + 1e-6
        assert np.abs(x[:, 0:3] - previous[:, 0:3]).max() > 0.01
        np.testing.assert_allclose(np.linalg.norm(x[:, 3:6], axis=1), 1.0, atol=1e-5)
        priv = env.get_observations()["critic"].numpy()[:, -PRIVILEGED_DIM:]
        assert np.all(np.isfinite(priv))
    finally:
        env.close()


def test_dagger_student_learns_the_teachers_actions(tiny_config, tmp_path):
    cfg = tiny_config.replace(total_steps=8 * 8 * 12, dagger=tiny_config.dagger.__class__(
        steps_per_iteration=8, buffer_size=2048, batch_size=128, epochs=10, normalise_after_iterations=1))
    trainer = make_trainer(cfg, tmp_path, progress=False)
    try:
        figures = trainer.learn()
        assert trainer.iteration == 12 and all(math.isfinite(v) for v in figures.values())
        # fitting explains most of the teacher's labels (in u, the robot's action) on the
        # aggregated states: their mean square error is well under the labels' variance
        x, y = (torch.from_numpy(a[:trainer.size]) for a in (trainer.inputs, trainer.labels))
        with torch.no_grad():
            mse = float(torch.mean((trainer.net(x) - y) ** 2))
        assert trainer.size > 300 and mse < 0.5 * float(torch.var(y, dim=0).mean())
        assert trainer.beta() < 1.0 and trainer.learning_rate() < cfg.dagger.learning_rate
    finally:
        trainer.close()
    for name in ("latest.pt", "policy.pt", "config.json"):
        assert (tmp_path / name).is_file()
    slim = load_pupper_checkpoint(tmp_path / "policy.pt")
    assert "train" not in slim and slim["meta"]["algorithm"] == "dagger" and slim["meta"]["train_steps"] == 768
    PupperPolicy.load(tmp_path)  # a run directory loads its latest.pt


def test_ppo_starts_from_the_student_and_resumes(trained_checkpoint, tmp_path):
    cfg = saved_config(trained_checkpoint).replace(algorithm="ppo", total_steps=128 + 8 * 8 * 2, save_interval=1)
    cfg = cfg.replace(ppo=cfg.ppo.__class__(num_steps_per_env=8, num_learning_epochs=1, num_mini_batches=2,
                                            critic_warmup_iterations=1))
    student = PupperPolicy.load(trained_checkpoint / "policy.pt").net
    trainer = make_trainer(cfg, tmp_path, resume=trained_checkpoint, progress=False, command="gaitpref train B")
    try:
        obs = trainer.env.get_observations()
        with torch.no_grad():
            mean = torch.tanh(trainer.alg.actor(obs))
            torch.testing.assert_close(mean, student(obs["actor"]))
        actor_before = {k: v.clone() for k, v in trainer.alg.actor.mlp.state_dict().items()}
        figures = trainer.learn()
        assert figures["critic_warmup"] == 0.0 and all(math.isfinite(v) for v in figures.values())
        assert any(k.startswith("reward/") for k in figures)
        changed = any(not torch.equal(v, trainer.alg.actor.mlp.state_dict()[k]) for k, v in actor_before.items())
        assert changed
        # the input normalisation stays the student's
        torch.testing.assert_close(trainer.alg.actor.obs_normalizer._mean[0], student.obs_mean)
    finally:
        trainer.close()
    payload = load_pupper_checkpoint(tmp_path / "latest.pt")
    assert payload["meta"]["algorithm"] == "ppo" and payload["train"]["steps"] == 256
    assert "&&" in payload["meta"]["train_command"] or payload["meta"]["train_command"] == "gaitpref train B"
    resumed = make_trainer(saved_config(tmp_path).replace(total_steps=256 + 64), tmp_path, resume=tmp_path,
                           progress=False)
    try:
        assert resumed.iteration == payload["train"]["iteration"]
        resumed.learn()
        assert resumed.steps == 320
    finally:
        resumed.close()


def test_the_anchor_pulls_ppo_toward_the_student_it_started_from_and_resumes_with_it(trained_checkpoint, tmp_path):
    """[ppo] anchor_coef: the anchor is the DAgger student; its pull shrinks the actor's
    pre-tanh distance to it on the same states; its coefficient decays linearly; a resumed PPO
    run keeps the anchor it started from, not its own actor."""
    cfg = saved_config(trained_checkpoint).replace(algorithm="ppo", total_steps=128 + 8 * 8, save_interval=1)
    cfg = cfg.replace(ppo=cfg.ppo.__class__(num_steps_per_env=8, num_learning_epochs=1, num_mini_batches=2,
                                            anchor_coef=20.0, anchor_decay_iterations=4, anchor_batches=2))
    student = PupperPolicy.load(trained_checkpoint / "policy.pt").net
    trainer = make_trainer(cfg, tmp_path, resume=trained_checkpoint, progress=False)
    try:
        for k, v in student.mlp.state_dict().items():
            torch.testing.assert_close(trainer.anchor.state_dict()[k], v)
        inputs = trainer.env.get_observations()["actor"]
        actor = trainer.alg.actor
        with torch.no_grad():
            for p in actor.mlp.parameters():
                p.add_(0.05 * torch.randn_like(p))

        def distance() -> float:
            with torch.no_grad():
                x = actor.obs_normalizer(inputs)
                return float(torch.nn.functional.huber_loss(actor.mlp(x), trainer.anchor(x)))

        before = distance()
        for _ in range(5):
            trainer._pull_to_anchor(inputs)
        assert distance() < 0.7 * before
        assert trainer.anchor_coef() == 20.0
        figures = trainer.learn()
        assert math.isfinite(figures["loss_anchor"]) and figures["anchor_coef"] == 20.0
        assert trainer.anchor_coef() == 15.0  # one PPO iteration of four
    finally:
        trainer.close()
    resumed = make_trainer(saved_config(tmp_path).replace(total_steps=128 + 8 * 8 * 2), tmp_path, resume=tmp_path,
                           progress=False)
    try:
        for k, v in student.mlp.state_dict().items():
            torch.testing.assert_close(resumed.anchor.state_dict()[k], v)
        assert not all(torch.equal(v, resumed.alg.actor.mlp.state_dict()[k]) for k, v in student.mlp.state_dict().items())
        assert resumed.anchor_coef() == 15.0
    finally:
        resumed.close()


def test_a_robot_that_does_not_reset_sees_exactly_its_own_last_frames(tiny_config):
    """While its neighbours reset, robot 0's history is its own last H frames, newest first,
    each pushed once: its IMU one step late (lagged robot), its joints and last action now."""
    from gaitpref.policies import pupper

    cfg = tiny_config.replace(env=EnvSettings(push_interval_s=0.0, obs_noise=0.0, imu_latency_p=1.0,
                                              randomisation=Randomisation(), omega_resample_s=0.0))
    env = PupperTrainEnv(cfg)
    h = cfg.policy.history
    rng = np.random.default_rng(3)
    try:
        imu = lambda: np.concatenate([env._obs["base_ang_vel"][0], env._obs["gravity"][0]])  # noqa: E731
        # the first frame, pushed at the start: the start's IMU (not lagged onto anything), no last action
        start = {key: value[:1] for key, value in env._obs.items()}
        previous_imu, expected = imu(), [pupper.robot_frames(start, env.omega[:1], np.zeros((1, 12)))[0]]
        resets = 0
        for k in range(12):
            if k % 3 == 1:  # the neighbours' episodes end at this step: the env resets them
                env.env.steps[1:] = env.env.max_steps - 1
            u = rng.uniform(-0.3, 0.3, (8, 12))
            _, terminated, truncated, _ = env.step_u(u)
            assert not (terminated[0] or truncated[0])
            resets += int((terminated | truncated)[1:].sum())
            obs = {key: value[:1] for key, value in env._obs.items()}
            lagged = {**obs, "base_ang_vel": previous_imu[None, :3], "gravity": previous_imu[None, 3:]}
            expected.insert(0, pupper.robot_frames(lagged, env.omega[:1], u[:1])[0])
            previous_imu = imu()
            got = env.frames[0]
            want = np.array((expected + [pupper.empty_history(1, h)[0, 0]] * h)[:h])
            np.testing.assert_allclose(got, want, atol=1e-12)
        assert resets >= 3 * 7
    finally:
        env.close()


def test_the_robots_one_tick_action_delay_applies_the_previous_steps_targets(tiny_config):
    """action_latency_p = 1: every step the motors get the targets commanded one step before
    (the reset pose at the first), as the robot's controller with its one-tick delay does."""
    from gaitpref.robot import model as robot

    quiet = dict(push_interval_s=0.0, obs_noise=0.0, randomisation=Randomisation(), omega_resample_s=0.0)
    rng = np.random.default_rng(5)
    us = rng.uniform(-0.5, 0.5, (6, 8, 12))
    applied = {}
    for p in (0.0, 1.0):
        env = PupperTrainEnv(tiny_config.replace(env=EnvSettings(action_latency_p=p, **quiet)))
        try:
            applied[p] = []
            reset_pose = np.clip(robot.DEFAULT_POSE, env.env.lower, env.env.upper)  # the board's clamp
            for u in us:
                env.step_u(u)
                applied[p].append(env.env.last_action.copy())
        finally:
            env.close()
    np.testing.assert_array_equal(applied[1.0][0], np.tile(reset_pose, (8, 1)))
    for k in range(1, len(us)):
        np.testing.assert_array_equal(applied[1.0][k], applied[0.0][k - 1])
    assert not np.allclose(applied[1.0][1], applied[0.0][1])


def test_a_per_step_latency_draw_lags_the_imu_at_some_steps_and_not_others(tiny_config):
    """latency_draw = "step": a fresh IMU-latency draw at every step (the robot's way), so a
    robot's IMU is late at about imu_latency_p of its steps, not at all or none of them."""
    env = PupperTrainEnv(tiny_config.replace(env=EnvSettings(latency_draw="step", imu_latency_p=0.5,
                                                             push_interval_s=0.0, omega_resample_s=0.0)))
    try:
        lagged = []
        for _ in range(40):
            env.step_u(np.zeros((8, 12)))
            lagged.append(env.imu_lagged.copy())
        share = np.mean(lagged, axis=0)
        assert np.all((share > 0.15) & (share < 0.85)), share
    finally:
        env.close()


def test_a_named_teacher_gives_its_files_settings_and_an_unknown_one_is_refused(tiny_config):
    """[dagger] teacher = NAME: the env's teacher runs gaitpref/train/teachers/NAME.json's
    controller settings (the rest the defaults); a name with no file stops the run up front."""
    import dataclasses
    import json

    from gaitpref.errors import ConfigError
    from gaitpref.policies.controller import ControllerConfig
    from gaitpref.train.config import TEACHERS_DIR, DaggerSettings

    cfg = tiny_config.replace(dagger=dataclasses.replace(tiny_config.dagger, teacher="robot_latency"))
    env = PupperTrainEnv(cfg.validate())
    try:
        env.teacher_targets()
        got = env._teacher.config
    finally:
        env.close()
    overrides = json.loads((TEACHERS_DIR / "robot_latency.json").read_text())
    for name, value in overrides.items():
        assert getattr(got, name) == tuple(value)
    assert got.height == ControllerConfig().height
    assert got != ControllerConfig()
    with pytest.raises(ConfigError, match="robot_latency"):
        tiny_config.replace(dagger=DaggerSettings(teacher="no_such_teacher")).validate()


def test_a_resumed_run_logs_each_iteration_once_with_the_harness_figures(tiny_config, tmp_path):
    """log.jsonl: a line per iteration, the robot harness's contract figures every
    eval_interval iterations; lines written after the checkpoint a run resumes from are
    dropped, so the resumed run's log has each iteration once."""
    import json

    cfg = tiny_config.replace(total_steps=8 * 8 * 3, save_interval=2, eval_interval=2,
                              dagger=tiny_config.dagger.__class__(steps_per_iteration=8, buffer_size=2048,
                                                                  batch_size=128, normalise_after_iterations=1))
    trainer = make_trainer(cfg, tmp_path, progress=False)
    try:
        trainer.learn()
    finally:
        trainer.close()
    lines = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [line["iteration"] for line in lines] == [1, 2, 3]
    assert {"contract/trot/falls", "contract/bound/worst_vel_err"} <= set(lines[1])
    assert "contract/trot/falls" not in lines[0]
    # resume from iteration 2's checkpoint (model_00002.pt), as after a crash past it
    (tmp_path / "latest.pt").write_bytes((tmp_path / "model_00002.pt").read_bytes())
    resumed = make_trainer(cfg.replace(total_steps=8 * 8 * 4), tmp_path, resume=tmp_path, progress=False)
    try:
        resumed.learn()
    finally:
        resumed.close()
    lines = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [line["iteration"] for line in lines] == [1, 2, 3, 4]


def test_the_training_env_clamps_targets_where_the_robots_board_does(tiny_config):
    """Targets end at the motor board's soft limits (0.1 rad inside the joint ranges), as on
    the robot and in the harness: a saturated action reaches them, not the ranges."""
    from gaitpref.robot import model as robot

    env = PupperTrainEnv(tiny_config)
    try:
        lo, hi = robot.joint_limits()
        np.testing.assert_allclose(env.lower, lo + robot.BOARD_SOFT_MARGIN)
        env.step_u(np.full((8, 12), 0.99))
        applied = env.env.last_action
        assert np.all(applied <= hi - robot.BOARD_SOFT_MARGIN + 1e-12)
        assert np.isclose(applied, hi - robot.BOARD_SOFT_MARGIN).any()
    finally:
        env.close()
