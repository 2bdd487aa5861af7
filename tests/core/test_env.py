import mujoco
import numpy as np
import pytest

from gaitpref.policies.controller import GaitController
from gaitpref.robot import model as robot
from gaitpref.errors import ConfigError
from gaitpref.sim.vec_env import OBS_KEYS, EnvConfig, PupperVecEnv, Randomisation


def test_model_figures_match_the_reference():
    """The robot's figures (pupper-v3.md sections 2-3), read back from the compiled model."""
    m = robot.load_model()
    assert sum(m.body_mass) == pytest.approx(3.170, abs=1e-6)
    assert m.opt.timestep == 0.004 and m.nu == 12
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER and m.opt.iterations == 2
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL and m.opt.impratio == 10
    assert np.allclose(m.actuator_gainprm[:, 0], 5.0) and np.allclose(m.actuator_biasprm[:, :3], [0, -5, -0.25])
    assert np.allclose(m.actuator_forcerange, [[-3, 3]] * 12) and m.actuator_forcelimited.all()
    assert np.allclose(m.dof_armature[6:], 0.0016) and np.allclose(m.dof_damping[6:], 0.01)
    assert np.allclose(m.dof_frictionloss[6:], 0.125)
    assert [m.joint(i).name for i in range(1, m.njnt)] == list(robot.JOINT_NAMES)
    assert [m.actuator(i).name for i in range(m.nu)] == list(robot.JOINT_NAMES)
    assert [m.actuator_trnid[i, 0] for i in range(m.nu)] == list(range(1, 13))
    base = m.body(robot.BASE_BODY)
    assert base.mass[0] == pytest.approx(1.506) and np.allclose(base.ipos, [0.025, 0, 0.015])
    assert np.allclose(m.keyframe("home").qpos[7:], robot.DEFAULT_POSE)
    lo, hi = robot.joint_limits(m)
    assert np.allclose(lo[:6], [-1.22, -0.42, -2.79, -2.51, -3.14, -0.71])
    assert np.allclose(hi[:6], [2.51, 3.14, 0.71, 1.22, 0.42, 2.79])
    # eight leg spheres collide (with each other too); the base box only with the floor
    spheres = [g for g in range(m.ngeom) if m.geom_contype[g] == 1 and m.geom_bodyid[g] > 0]
    assert sorted(m.geom_size[spheres, 0].round(5).tolist()) == [0.01995] * 4 + [0.025] * 4


def test_step_shapes_reward_terms_and_same_step_reset():
    env = PupperVecEnv(4, EnvConfig(episode_seconds=0.2, record=True))
    omega = np.array([[0.2, 0.0, 1, 0, 0]] * 4)
    env.set_omega(omega)
    obs, info = env.reset(seed=0)
    assert set(OBS_KEYS) <= set(obs) and obs["joint_pos"].shape == (4, 12)
    policy = GaitController()
    for _ in range(9):
        obs, rew, terminated, truncated, info = env.step(policy.act(obs, omega))
        assert rew.shape == (4,) and np.all(np.isfinite(rew)) and not truncated.any()
        assert np.allclose(rew, sum(info["reward_terms"].values()))
    assert set(info["reward_terms"]) == {"velocity", "pitch", "gait", "action_rate", "torque",
                                         "body_rate", "heading"}
    obs, rew, terminated, truncated, info = env.step(policy.act(obs, omega))
    # 0.2 s episodes end at step 10: the same step resets them; the record is the last step's
    assert truncated.all() and info["done"].all()
    assert np.allclose(info["record"]["time"], 0.2) and np.allclose(obs["time"], 0.0)
    assert np.allclose(obs["joint_pos"], env.state[:, 8:20]) and np.allclose(obs["last_action"], robot.DEFAULT_POSE)
    obs, *_ = env.step(policy.act(obs, omega))
    assert np.allclose(obs["time"], 0.02)
    env.close()


def test_fall_is_detected_and_reported():
    env = PupperVecEnv(2, EnvConfig())
    env.reset(seed=0)
    # robot 1 starts lying on its side (90 degrees of roll), robot 0 stands
    env.state[1, 4:8] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]
    env.state[1, 3] = 0.08
    _, _, terminated, _, info = env.step(np.tile(robot.DEFAULT_POSE, (2, 1)))
    assert info["fell"].tolist() == [False, True] and terminated.tolist() == [False, True]
    env.close()


def test_instability_resets_and_reports_without_crashing():
    env = PupperVecEnv(3, EnvConfig())
    obs, _ = env.reset(seed=0)
    env.state[1, 25] = np.nan  # corrupt one robot's velocity
    obs, rew, terminated, _, info = env.step(np.tile(robot.DEFAULT_POSE, (3, 1)))
    assert info["unstable"].tolist() == [False, True, False]
    assert terminated[1] and np.all(np.isfinite(rew[[0, 2]]))
    obs, *_ = env.step(np.tile(robot.DEFAULT_POSE, (3, 1)))
    assert np.all(np.isfinite(env.state))
    env.close()


def test_mass_and_servo_randomisation_change_the_physics_and_redraw_at_reset():
    dr = EnvConfig(randomisation=Randomisation(mass_range=(0.9, 1.2), com_shift=0.02, kp_range=(0.8, 1.1),
                                              kd_range=(0.8, 1.4)))
    env = PupperVecEnv(6, dr, seed=5)
    env.reset(seed=5)
    base = env.model
    masses = np.array([m.body_mass.sum() for m in env.models])
    assert np.all((masses >= 0.9 * base.body_mass.sum() - 1e-9) & (masses <= 1.2 * base.body_mass.sum() + 1e-9))
    assert len(set(np.round(masses, 6))) == 6
    kp = np.array([m.actuator_gainprm[0, 0] for m in env.models])
    assert np.allclose(kp, env.kp[:, 0]) and np.allclose([m.actuator_biasprm[0, 1] for m in env.models], -kp)
    assert np.allclose([m.actuator_biasprm[0, 2] for m in env.models], -env.kd[:, 0])
    assert base.body_mass.sum() == pytest.approx(robot.MASS, abs=0.05)  # the shared model is untouched
    before = masses.copy()
    env.reset_envs(np.array([0]))
    after = np.array([m.body_mass.sum() for m in env.models])
    assert after[0] != before[0] and np.array_equal(after[1:], before[1:])
    env.close()


def test_a_nominal_share_of_resets_draws_the_robot_as_described():
    """With nominal_share 0.5, about half the robots get the description's model exactly (its
    masses, friction, centre of mass, gains and no latency), the rest a redrawn one."""
    ranges = Randomisation(friction_range=(0.6, 1.4), mass_range=(0.9, 1.2), com_shift=0.02,
                           kp_range=(0.9, 1.1), kd_range=(0.8, 1.4), max_latency_s=0.004, nominal_share=0.5)
    env = PupperVecEnv(40, EnvConfig(randomisation=ranges), seed=2)
    env.reset(seed=2)
    base = env.model
    nominal = np.array([np.array_equal(m.body_mass, base.body_mass) and np.array_equal(m.geom_friction, base.geom_friction)
                        and np.array_equal(m.body_ipos, base.body_ipos) for m in env.models])
    assert 10 <= nominal.sum() <= 30
    assert np.all(env.kp[nominal] == robot.KP) and np.all(env.kd[nominal] == robot.KD)
    assert np.all(env.latency[nominal] == 0) and np.any(env.latency[~nominal] > 0)
    assert np.all(env.kp[~nominal] != robot.KP)
    env.close()
    with pytest.raises(ConfigError, match="nominal_share"):
        Randomisation(nominal_share=1.5).validate()


def test_heavier_softer_robot_stands_lower():
    """The randomised parameters reach MuJoCo: standing on the same targets, a heavy robot on
    soft servos sags further than a light one on stiff servos."""
    heights = []
    for mass, kp in ((0.8, 1.2), (1.3, 0.7)):
        env = PupperVecEnv(1, EnvConfig(randomisation=Randomisation(mass_range=(mass, mass), kp_range=(kp, kp)),
                                        init_noise=0.0), seed=0)
        env.reset(seed=0)
        for _ in range(50):
            obs, *_ = env.step(robot.DEFAULT_POSE[None])
        heights.append(obs["base_pos"][0, 2])
        env.close()
    assert heights[1] < heights[0] - 0.003  # 6 mm apart; the joints' friction (0.125 N m) holds some


def test_action_latency_holds_the_previous_targets_for_its_physics_steps():
    """With a full control step of latency the new targets act one step late: the two
    robots' joints part only after the delayed one's targets arrive."""
    prompt = PupperVecEnv(1, EnvConfig(init_noise=0.0), seed=0)
    late = PupperVecEnv(1, EnvConfig(init_noise=0.0, randomisation=Randomisation(max_latency_s=0.02)), seed=0)
    late.reset(seed=0)
    prompt.reset(seed=0)
    late.latency[:] = late.substeps  # the most the range allows, fixed for the check
    bent = robot.DEFAULT_POSE[None] + 0.3
    moved = []
    for env in (prompt, late):
        obs, *_ = env.step(bent)
        moved.append(np.abs(obs["joint_pos"] - robot.DEFAULT_POSE).max())
        env.close()
    assert moved[0] > 0.05 and moved[1] < 0.02


def test_pushes_and_friction_randomisation_run():
    env = PupperVecEnv(8, EnvConfig(push_interval_s=0.5, randomisation=Randomisation(friction_range=(0.6, 1.4))), seed=3)
    omega = np.array([[0.0, 0.0, 1, 0, 0]] * 8)
    obs, _ = env.reset(seed=3)
    frictions = {m.geom_friction[0, 0] for m in env.models}
    assert len(frictions) > 1
    policy = GaitController()
    for _ in range(60):
        obs, *_ = env.step(policy.act(obs, omega))
    assert np.all(np.isfinite(env.state))
    env.close()
