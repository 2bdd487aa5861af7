"""The MJCF is the real Pupper v3: forward kinematics against shared/reference/pupper-v3.md
(sections 1.3-1.4, computed there from the robot's own MJCF), to 1 mm; and the controller's
analytic leg kinematics against MuJoCo's."""

import mujoco
import numpy as np
import pytest

from gaitpref.policies import leg_ik
from gaitpref.robot import model as robot

# base frame, m: (zero pose, default pose), legs FR, FL, BR, BL
FEET = {"zero": [(0.06881, -0.10150, -0.11156), (0.06881, 0.10150, -0.11156),
                 (-0.08119, -0.09050, -0.11156), (-0.08119, 0.09050, -0.11156)],
        "default": [(0.06574, -0.10150, -0.14144), (0.06574, 0.10150, -0.14144),
                    (-0.08426, -0.09050, -0.14144), (-0.08426, 0.09050, -0.14144)]}
KNEES = {"zero": {"front_r": (0.0065, -0.0835, -0.0494), "back_r": (-0.1435, -0.0725, -0.0494)},
         "default": {"front_r": (0.0215, -0.0835, -0.06535), "back_r": (-0.1285, -0.0725, -0.06535)}}
# foot displacement (mm, base frame) per +0.1 rad on one joint from the default pose; the back
# legs move as the front leg on the same side
DELTA_FOOT_MM = {"r_1": (14.2, 0, -0.2), "r_2": (-0.6, -13.3, 2.4), "r_3": (7.4, 0, 4.8),
                 "l_1": (-14.1, 0, 1.6), "l_2": (0.3, -13.5, -1.1), "l_3": (-7.8, 0, -4.0)}
POSES = {"zero": np.zeros(12), "default": robot.DEFAULT_POSE}


@pytest.fixture(scope="module")
def model():
    return robot.load_model()


def _kinematics(model, joints):
    data = mujoco.MjData(model)
    data.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]  # base at the origin, upright: world = base frame
    data.qpos[7:] = joints
    mujoco.mj_kinematics(model, data)
    feet = np.array([data.site(s).xpos for s in robot.FOOT_SITES])
    knees = {leg: data.body(f"leg_{leg}_3").xpos.copy() for leg in robot.LEGS}
    return feet, knees


@pytest.mark.parametrize("pose", ["zero", "default"])
def test_feet_and_knees_where_the_robot_has_them(model, pose):
    feet, knees = _kinematics(model, POSES[pose])
    np.testing.assert_allclose(feet, FEET[pose], atol=1e-3)
    for leg, want in KNEES[pose].items():
        np.testing.assert_allclose(knees[leg], want, atol=1e-3)


@pytest.mark.parametrize("leg", robot.LEGS)
@pytest.mark.parametrize("joint", [1, 2, 3])
def test_each_joint_moves_the_foot_as_the_robots_does(model, leg, joint):
    index = robot.LEGS.index(leg) * 3 + joint - 1
    bent = robot.DEFAULT_POSE.copy()
    bent[index] += 0.1
    before, _ = _kinematics(model, robot.DEFAULT_POSE)
    after, _ = _kinematics(model, bent)
    moved = after - before
    side = leg.split("_")[1]
    np.testing.assert_allclose(moved[robot.LEGS.index(leg)] * 1000, DELTA_FOOT_MM[f"{side}_{joint}"], atol=1.0)
    others = [i for i in range(4) if i != robot.LEGS.index(leg)]
    assert np.abs(moved[others]).max() < 1e-12


def test_mass_com_and_standing_height(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.keyframe("home").id)
    mujoco.mj_forward(model, data)
    assert data.subtree_com[1] - data.qpos[:3] == pytest.approx([0.0, 0.0, -0.0107], abs=2e-4)
    # the keyframe stands with the feet just touching: foot centres one radius up
    feet, _ = _kinematics(model, robot.DEFAULT_POSE)
    assert data.qpos[2] + feet[:, 2] == pytest.approx([robot.FOOT_RADIUS] * 4, abs=2e-4)
    # settled under the kp 5 / kd 0.25 servos for 3 s: 0.1553 m (pupper-v3.md 1.4)
    data.ctrl[:] = robot.DEFAULT_POSE
    for _ in range(750):
        mujoco.mj_step(model, data)
    assert data.qpos[2] == pytest.approx(0.1553, abs=1e-3)


def test_constants_match_the_model(model):
    data = mujoco.MjData(model)
    data.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]
    mujoco.mj_kinematics(model, data)
    hips = np.array([data.body(f"leg_{leg}_1").xpos for leg in robot.LEGS])
    np.testing.assert_allclose(hips, robot.HIP_POSITIONS, atol=1e-9)
    feet, knees = _kinematics(model, np.zeros(12))
    np.testing.assert_allclose(knees["front_r"] - hips[0], robot.KNEE_OFFSET, atol=1e-6)
    np.testing.assert_allclose(feet - np.array([knees[leg] for leg in robot.LEGS]), robot.foot_offsets(), atol=1e-6)
    assert model.body_subtreemass[1] == pytest.approx(robot.MASS)


def test_analytic_leg_kinematics_match_mujoco(model):
    rng = np.random.default_rng(0)
    data = mujoco.MjData(model)
    joints = robot.DEFAULT_POSE + rng.uniform(-0.5, 0.5, (50, 12)) * np.array([1.0, 0.6, 1.0] * 4)
    for q in joints:
        feet, _ = _kinematics(model, q)
        np.testing.assert_allclose(leg_ik.foot_fk(q[None])[0], feet - robot.HIP_POSITIONS, atol=1e-12)
    # inverse kinematics returns the same joint angles (the knee-back branch)
    np.testing.assert_allclose(leg_ik.foot_ik(leg_ik.foot_fk(joints)), joints, atol=1e-9)
    # the holding torques are -J^T f with MuJoCo's foot Jacobian
    q = joints[0]
    data.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]
    data.qpos[7:] = q
    mujoco.mj_forward(model, data)
    force = rng.normal(size=(1, 4, 3))
    tau = leg_ik.holding_torques(q[None], force)[0]
    for leg, site in enumerate(robot.FOOT_SITES):
        jac = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jac, None, model.site(site).id)
        np.testing.assert_allclose(tau[leg], -jac[:, 6 + 3 * leg:9 + 3 * leg].T @ force[0, leg], atol=1e-12)


def test_ik_pulls_unreachable_targets_onto_the_reachable_shell():
    far = np.array([[[0.0, 0.0, -0.5]] * 4])
    reached = leg_ik.foot_fk(leg_ik.foot_ik(far))
    assert np.all(np.isfinite(reached))
    np.testing.assert_allclose(np.linalg.norm(reached, axis=-1)[0], leg_ik.MAX_REACH, atol=1e-9)
