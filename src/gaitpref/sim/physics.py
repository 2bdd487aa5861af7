"""The physics core: a batch of Pupper v3 robots in MuJoCo, stepped in C by `mujoco.rollout`.

What every simulation of the robot shares, whoever decides the joint targets: the training
env (gaitpref.sim.vec_env) and the robot harness's controller loop (gaitpref.deploy.harness)
both stand on `RobotBatch`. It owns the models (one per robot where each has its own gains or
randomised figures), the state (MuJoCo's FULLPHYSICS vector per robot: `QPOS`, `QVEL`), the
standing start, the domain randomisation's draws, the servo gains, stepping with its
stability checks, foot contacts, pushes, the per-step record (gaitpref.sim.record) and the
fall test; `assemble_records` turns the steps of a batch into one record per robot.

Random draws take the caller's generator and happen in the order each method documents, so
a caller's seeded sequence is its own.
"""

from __future__ import annotations

import copy
import os
from typing import Sequence

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from gaitpref.robot import kinematics as kin
from gaitpref.robot import model as robot
from gaitpref.sim.record import STEP_KEYS

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
# FULLPHYSICS layout of the robot's model: time, qpos (7 free joint + 12), qvel (6 + 12), ...
QPOS = slice(1, 1 + 7 + robot.NUM_JOINTS)
QVEL = slice(QPOS.stop, QPOS.stop + 6 + robot.NUM_JOINTS)
# the standing start's base height above the feet-just-touching pose (m): the robot settles
# onto its feet instead of starting in penetration
START_CLEARANCE = 0.002
# a simulation is unstable when a joint or base speed passes this (rad/s, m/s)
MAX_SPEED = 1e3
# a push starts between half and one whole interval after its schedule starts
FIRST_PUSH = (0.5, 1.0)


def sim_threads(nthread: int = 0) -> int:
    """`nthread`, or $GAITPREF_SIM_THREADS, else 2 (one per core of the machine it was built on)."""
    return int(nthread) or int(os.environ.get("GAITPREF_SIM_THREADS", "2"))


class RobotBatch:
    """`n` robots' physics at time step `physics_dt`. With `per_robot_models` each robot has
    its own model (its gains and randomised figures); otherwise all share one."""

    def __init__(self, n: int, physics_dt: float, per_robot_models: bool = False, nthread: int = 0):
        self.n = int(n)
        self.physics_dt = float(physics_dt)
        model = robot.load_model()
        if abs(self.physics_dt - model.opt.timestep) > 1e-12:
            model.opt.timestep = self.physics_dt
        self.model = model
        self.models = [copy.copy(model) for _ in range(self.n)] if per_robot_models else [model] * self.n
        self.nthread = nthread = sim_threads(nthread)
        self._datas = [mujoco.MjData(model) for _ in range(nthread)]
        self._runner = mj_rollout.Rollout(nthread=nthread)
        self._scratch = mujoco.MjData(model)
        self.nstate = mujoco.mj_stateSize(model, STATE_SPEC)
        self.touch_adr = np.array([model.sensor(name).adr[0] for name in robot.TOUCH_SENSORS])
        self.lower, self.upper = robot.joint_limits(model)
        self.state = np.zeros((self.n, self.nstate))
        self._out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.sensor = np.zeros((self.n, 0, model.nsensordata))  # the last step's, per physics step

    # views of the state -----------------------------------------------------------------------
    def qpos(self) -> np.ndarray:
        return self.state[:, QPOS]

    def qvel(self) -> np.ndarray:
        return self.state[:, QVEL]

    def joint_pos(self) -> np.ndarray:
        return self.state[:, QPOS][:, 7:]

    def base_quat(self) -> np.ndarray:
        return self.state[:, QPOS][:, 3:7]

    # starting and randomising -----------------------------------------------------------------
    def standing_start(self, ids: Sequence[int], rng: np.random.Generator, joint_noise: float) -> None:
        """Robots `ids` standing in the default pose plus N(0, joint_noise) rad per joint (12
        normal draws per robot, in order), feet just touching, at rest."""
        d = self._scratch
        for i in ids:
            mujoco.mj_resetData(self.model, d)
            d.qpos[7:] = robot.DEFAULT_POSE + rng.normal(0, joint_noise, robot.NUM_JOINTS)
            d.qpos[2] = robot.STAND_HEIGHT + START_CLEARANCE
            mujoco.mj_forward(self.model, d)
            mujoco.mj_getState(self.model, d, self.state[i], STATE_SPEC)

    def randomise(self, i: int, rng: np.random.Generator, ranges) -> tuple[float, float]:
        """Redraw robot i's model from `ranges` (a gaitpref.sim.vec_env.Randomisation), in
        this order: floor and leg friction, whole-robot mass and inertia, base centre-of-mass
        shift (x, y); then the servo kp and kd scales it returns (the caller owns the gains)."""
        base, m = self.model, self.models[i]
        body = base.body(robot.BASE_BODY).id
        m.geom_friction[:, 0] = base.geom_friction[:, 0] * rng.uniform(*ranges.friction_range)
        mass = rng.uniform(*ranges.mass_range)
        m.body_mass[:] = base.body_mass * mass
        m.body_inertia[:] = base.body_inertia * mass
        m.body_ipos[body] = base.body_ipos[body]
        m.body_ipos[body, :2] += rng.uniform(-ranges.com_shift, ranges.com_shift, 2)
        return rng.uniform(*ranges.kp_range), rng.uniform(*ranges.kd_range)

    def set_gains(self, i: int, kp, kd) -> None:
        """Robot i's position servos: torque kp (target - q) - kd qd (a scalar or one per joint)."""
        m = self.models[i]
        m.actuator_gainprm[:, 0] = kp
        m.actuator_biasprm[:, 1] = -kp
        m.actuator_biasprm[:, 2] = -kd

    # stepping ---------------------------------------------------------------------------------
    def step(self, control: np.ndarray) -> np.ndarray:
        """Physics for control (n, nstep, 12) joint targets, one per physics step. Returns
        `unstable` (n,): MuJoCo resets a diverging simulation itself (bad qacc/qvel warnings),
        which shows as a clock that did not advance; non-finite state and runaway speeds are
        caught too. An unstable robot keeps its state from before the step."""
        nstep = control.shape[1]
        if nstep not in self._out:
            self._out[nstep] = (np.zeros((self.n, nstep, self.nstate)),
                                np.zeros((self.n, nstep, self.model.nsensordata)))
        out_state, out_sensor = self._out[nstep]
        control = np.ascontiguousarray(control, dtype=np.float64)
        if control.shape != (self.n, nstep, robot.NUM_JOINTS):
            raise ValueError(f"control must be ({self.n}, nstep, {robot.NUM_JOINTS}), got {control.shape}")
        # every array is ours, C-ordered float64 of the shapes rollout wants: its per-call
        # checks (two mj_stateSize per model) would be a few % of the step
        self._runner.rollout(self.models, self._datas, self.state, control, nstep=nstep,
                             state=out_state, sensordata=out_sensor, skip_checks=True)
        new = out_state[:, -1]
        expected_time = self.state[:, 0] + nstep * self.physics_dt
        unstable = (~np.all(np.isfinite(new), axis=1)
                    | (np.abs(new[:, 0] - expected_time) > 1e-6)
                    | (np.nan_to_num(np.abs(new[:, QVEL]), nan=np.inf).max(axis=1) > MAX_SPEED))
        self.state[:] = np.where(unstable[:, None], self.state, new)
        self.sensor = out_sensor
        return unstable

    def contacts(self, threshold: float, last_steps: int | None = None) -> np.ndarray:
        """(n, 4) feet FR, FL, BR, BL in {0, 1}: touching (force above `threshold` N on its
        touch sensor) in at least half of the last step's physics steps (its last
        `last_steps` of them, if given)."""
        touch = self.sensor[:, -(last_steps or self.sensor.shape[1]):, self.touch_adr]
        return ((touch > threshold).sum(axis=1) / touch.shape[1] >= 0.5).astype(np.float64)

    def kick(self, ids: np.ndarray, rng: np.random.Generator, speed: float) -> None:
        """A push: `speed` m/s added to robots `ids`' horizontal base velocity, each in a
        direction drawn uniformly (one draw per robot)."""
        angle = rng.uniform(0, 2 * np.pi, len(ids))
        self.state[ids, QVEL.start:QVEL.start + 2] += speed * np.stack([np.cos(angle), np.sin(angle)], axis=1)

    # what a step shows ------------------------------------------------------------------------
    def observe(self) -> dict[str, np.ndarray]:
        """The base's pose and velocities (linear in the world frame, angular in the body
        frame, as MuJoCo's free joint has them) and the joints', copies (n, ...)."""
        qpos, qvel = self.state[:, QPOS], self.state[:, QVEL]
        return {"base_pos": qpos[:, 0:3].copy(), "base_quat": qpos[:, 3:7].copy(),
                "base_lin_vel": qvel[:, 0:3].copy(), "base_ang_vel": qvel[:, 3:6].copy(),
                "joint_pos": qpos[:, 7:].copy(), "joint_vel": qvel[:, 6:].copy()}

    def record(self, observed: dict[str, np.ndarray], time: np.ndarray, contacts: np.ndarray,
               action: np.ndarray, torque: np.ndarray, heading: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The step's record (gaitpref.sim.record's STEP_KEYS) from `observe()`'s dict
        (`heading`: the base's, where the caller has it)."""
        quat, lin = observed["base_quat"], observed["base_lin_vel"]
        return {"time": time, "qpos": self.state[:, QPOS].copy(), "base_pos": observed["base_pos"],
                "base_quat": quat, "base_lin_vel": lin, "base_ang_vel": observed["base_ang_vel"],
                "forward_velocity": kin.forward_velocity(quat, lin, heading), "pitch": kin.pitch(quat),
                "contacts": contacts, "joint_pos": observed["joint_pos"], "joint_vel": observed["joint_vel"],
                "action": action, "torque": torque}

    def fallen(self, fall_height: float, fall_up_z: float) -> np.ndarray:
        qpos = self.state[:, QPOS]
        return fallen(qpos[:, 2], qpos[:, 3:7], fall_height, fall_up_z)

    def close(self) -> None:
        self._runner.close()


def fallen(base_height: np.ndarray, base_quat: np.ndarray, fall_height: float, fall_up_z: float) -> np.ndarray:
    """The fall test: the base centre below `fall_height` m (the body is on the ground) or
    its up axis's world z below `fall_up_z` (tilted past arccos(fall_up_z))."""
    return (base_height < fall_height) | (kin.up_axis_z(base_quat) < fall_up_z)


def servo_torque(kp, kd, target: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """The position servos' torque kp (target - q) - kd qd, clipped to the motors' limit."""
    return np.clip(kp * (target - q) - kd * qd, -robot.TORQUE_LIMIT, robot.TORQUE_LIMIT)


def first_push_times(rng: np.random.Generator, n: int, interval: float, start=0.0) -> np.ndarray:
    """When each of n robots' first push comes: `start` plus a uniform share FIRST_PUSH of `interval`."""
    return start + rng.uniform(*FIRST_PUSH, n) * interval


def assemble_records(steps: list[dict[str, np.ndarray]], start: np.ndarray, stop: np.ndarray, dt: float,
                     omegas: Sequence, fell: np.ndarray, unstable: np.ndarray, **flags: np.ndarray
                     ) -> list[dict[str, np.ndarray]]:
    """One record per robot i from a batch's step records: its steps start[i]:stop[i] (an
    empty record where there are none), with dt, its omega (an Omega), fell, unstable and any
    further per-robot `flags`."""
    records = []
    for i, omega in enumerate(omegas):
        rec = {key: np.stack([s[key][i] for s in steps[start[i]:stop[i]]]) if stop[i] > start[i]
               else np.zeros((0,) + steps[0][key].shape[1:] if steps else (0,)) for key in STEP_KEYS}
        rec.update(dt=np.float64(dt), omega=omega.to_array(), fell=np.bool_(fell[i]),
                   unstable=np.bool_(unstable[i]), **{k: np.bool_(v[i]) for k, v in flags.items()})
        records.append(rec)
    return records
