"""A vectorised MuJoCo environment of many Pupper v3 robots, conditioned on omega.

Physics for all robots is stepped in C by `mujoco.rollout` over a thread pool (both cores),
5 substeps of 4 ms per 50 Hz control step (`EnvConfig.control_dt` / `substeps` set another). `reset(seed) -> (obs, info)` and
`step(actions) -> (obs, reward, terminated, truncated, info)` as in Gymnasium's vector envs,
with one reset behaviour, rsl-rl's: a robot whose episode ends (a fall, an unstable
simulation, or the time limit) is reset at the end of that same step, so the returned
observation is its new episode's first. What the ending step itself looked like is in `info`:
`info["record"]` (the step's record, with `EnvConfig.record`) is taken before any reset, so a
recording ends exactly at the fall.

Observations are a dict of arrays with a leading batch axis (see `OBS_KEYS`). The reward is
r_omega (gaitpref.task.reward) on the env's own gait clock; `info["reward_terms"]` holds each
scaled term by name.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout

from gaitpref.errors import ConfigError
from gaitpref.robot import model as robot
from gaitpref.robot import kinematics as kin
from gaitpref.task.gaits import GAITS
from gaitpref.task.reward import RewardFeatures, RewardWeights, reward_terms

OBS_KEYS = ("time", "base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "gravity",
            "joint_pos", "joint_vel", "last_action", "contacts")

_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
_QPOS = slice(1, 1 + 19)  # FULLPHYSICS layout: time, qpos (19), qvel (18)
_QVEL = slice(20, 20 + 18)
_OWN_CLOCK = {g: 0.0 for g in GAITS}  # the gait patterns' phase is the env's clock: shift 0


@dataclass(frozen=True)
class Randomisation:
    """Domain randomisation, drawn per robot at every reset (pupper-v3.md section 6 lists the
    robot's own training ranges; all off by default): floor friction, whole-robot mass, base
    centre-of-mass shift (m, x and y, uniform within +-), servo kp and kd scales, and an action
    latency of up to `max_latency_s` (whole physics steps) during which the previous targets
    still apply."""

    friction_range: tuple[float, float] = (1.0, 1.0)
    mass_range: tuple[float, float] = (1.0, 1.0)
    com_shift: float = 0.0
    kp_range: tuple[float, float] = (1.0, 1.0)
    kd_range: tuple[float, float] = (1.0, 1.0)
    max_latency_s: float = 0.0

    @property
    def active(self) -> bool:
        return (any(tuple(r) != (1.0, 1.0) for r in (self.friction_range, self.mass_range,
                                                     self.kp_range, self.kd_range))
                or self.com_shift > 0 or self.max_latency_s > 0)

    def validate(self, where: str = "randomisation") -> "Randomisation":
        for name in ("friction_range", "mass_range", "kp_range", "kd_range"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ConfigError(f"{where}.{name} must be 0 < low <= high, got {list(getattr(self, name))}")
        if self.com_shift < 0:
            raise ConfigError(f"{where}.com_shift must be >= 0, got {self.com_shift}")
        if not 0 <= self.max_latency_s <= robot.CONTROL_DT:
            raise ConfigError(f"{where}.max_latency_s must be in [0, {robot.CONTROL_DT}] (one control step), "
                              f"got {self.max_latency_s}")
        return self


@dataclass(frozen=True)
class EnvConfig:
    episode_seconds: float = 20.0
    fall_height: float = 0.065  # base centre below this (m): the body is on the ground
    fall_up_z: float = 0.5  # body up-axis z below this (tilt > 60 degrees) is a fall
    contact_force: float = 1.0  # N on a foot's touch sensor to count as contact
    init_noise: float = 0.02  # rad of joint noise at reset
    push_interval_s: float = 0.0  # 0 disables pushes
    push_speed: float = 0.3  # m/s kick to the base's horizontal velocity
    randomisation: Randomisation = field(default_factory=Randomisation)
    compute_reward: bool = True  # rollouts score afterwards from the record; RL needs it live
    record: bool = False  # put each step's record (before any reset) in info["record"]
    nthread: int = 0  # 0: $GAITPREF_SIM_THREADS, else 2 (one per core here)
    # the control period and its physics steps (the MJCF's 4 ms timestep is replaced by
    # control_dt / substeps where they differ): 50 Hz as the robot's training, or the robot's
    # own 52 Hz policy tick (1/52 s, 5 steps of 1/260 s) for policies that count rhythm in ticks
    control_dt: float = robot.CONTROL_DT
    substeps: int = robot.SUBSTEPS
    # clamp the targets to the motor board's soft limits (robot.BOARD_SOFT_MARGIN inside the
    # joint ranges), as the real robot's board does, rather than to the ranges themselves
    board_limits: bool = False
    reward_weights: RewardWeights = field(default_factory=RewardWeights)


class PupperVecEnv:
    """`num_envs` Pupper v3 robots. Actions are joint position targets (num_envs, 12)."""

    metadata = {"autoreset_mode": "same_step"}

    def __init__(self, num_envs: int, config: EnvConfig = EnvConfig(), seed: int = 0):
        self.num_envs = int(num_envs)
        self.config = config
        self.control_dt = float(config.control_dt)
        self.substeps = int(config.substeps)
        if not (self.control_dt > 0 and self.substeps >= 1):
            raise ConfigError(f"control_dt must be > 0 and substeps >= 1, got {config.control_dt}, {config.substeps}")
        self.physics_dt = self.control_dt / self.substeps
        self.max_steps = int(round(config.episode_seconds / self.control_dt))
        base_model = robot.load_model()
        if abs(self.physics_dt - base_model.opt.timestep) > 1e-12:
            base_model.opt.timestep = self.physics_dt
        self.model = base_model
        self._rng = np.random.default_rng(seed)
        self.models = [base_model] * self.num_envs
        self.randomised = config.randomisation.active
        if self.randomised:  # one model per robot, its parameters redrawn at each of its resets
            self.models = [copy.copy(base_model) for _ in range(self.num_envs)]
        self.kp = np.full((self.num_envs, 1), robot.KP)
        self.kd = np.full((self.num_envs, 1), robot.KD)
        self.latency = np.zeros(self.num_envs, dtype=np.int64)  # physics steps
        nthread = config.nthread or int(os.environ.get("GAITPREF_SIM_THREADS", "2"))
        self._datas = [mujoco.MjData(base_model) for _ in range(nthread)]
        self._runner = mj_rollout.Rollout(nthread=nthread)
        self._scratch = mujoco.MjData(base_model)
        self._nstate = mujoco.mj_stateSize(base_model, _STATE_SPEC)
        self._touch_adr = np.array([base_model.sensor(name).adr[0] for name in robot.TOUCH_SENSORS])
        self.lower, self.upper = robot.joint_limits(base_model)
        if config.board_limits:
            self.lower, self.upper = self.lower + robot.BOARD_SOFT_MARGIN, self.upper - robot.BOARD_SOFT_MARGIN

        n = self.num_envs
        self.state = np.zeros((n, self._nstate))
        self.omega = np.tile(np.array([0.0, 0.0, 1.0, 0.0, 0.0]), (n, 1))
        self.steps = np.zeros(n, dtype=np.int64)
        self.last_action = np.tile(robot.DEFAULT_POSE, (n, 1))
        self.contacts = np.zeros((n, 4))
        self.torque = np.zeros((n, 12))
        self.heading_ref = np.zeros(n)  # the course reference (kinematics.follow_heading)
        self._next_push = np.full(n, np.inf)
        self._out_state = np.zeros((n, self.substeps, self._nstate))
        self._out_sensor = np.zeros((n, self.substeps, base_model.nsensordata))

    # configuration ----------------------------------------------------------------------------
    def _randomise(self, ids: np.ndarray) -> None:
        base, c, rng = self.model, self.config.randomisation, self._rng
        base_body = base.body(robot.BASE_BODY).id
        for i in ids:
            m = self.models[i]
            m.geom_friction[:, 0] = base.geom_friction[:, 0] * rng.uniform(*c.friction_range)
            mass = rng.uniform(*c.mass_range)
            m.body_mass[:] = base.body_mass * mass
            m.body_inertia[:] = base.body_inertia * mass
            m.body_ipos[base_body] = base.body_ipos[base_body]
            m.body_ipos[base_body, :2] += rng.uniform(-c.com_shift, c.com_shift, 2)
            self.kp[i] = robot.KP * rng.uniform(*c.kp_range)
            self.kd[i] = robot.KD * rng.uniform(*c.kd_range)
            m.actuator_gainprm[:, 0] = self.kp[i]
            m.actuator_biasprm[:, 1] = -self.kp[i]
            m.actuator_biasprm[:, 2] = -self.kd[i]
            if c.max_latency_s > 0:
                max_steps = min(int(round(c.max_latency_s / self.physics_dt)), self.substeps)
                self.latency[i] = rng.integers(0, max_steps + 1)

    def set_omega(self, omega: np.ndarray, env_ids: np.ndarray | None = None) -> None:
        omega = np.asarray(omega, dtype=np.float64)
        if env_ids is None:
            self.omega[:] = np.broadcast_to(omega, self.omega.shape)
        else:
            self.omega[env_ids] = omega

    # reset ------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if options and "omega" in options:
            self.set_omega(options["omega"])
        self.reset_envs(np.arange(self.num_envs))
        return self.observe(), {}

    def reset_envs(self, ids: np.ndarray) -> None:
        """Start new episodes for robots `ids`: standing in the default pose (plus joint
        noise), feet just touching, at rest."""
        if self.randomised:
            self._randomise(ids)
        d = self._scratch
        for i in ids:
            mujoco.mj_resetData(self.model, d)
            d.qpos[7:] = robot.DEFAULT_POSE + self._rng.normal(0, self.config.init_noise, 12)
            d.qpos[2] = robot.STAND_HEIGHT + 0.002
            mujoco.mj_forward(self.model, d)
            mujoco.mj_getState(self.model, d, self.state[i], _STATE_SPEC)
        self.steps[ids] = 0
        self.last_action[ids] = robot.DEFAULT_POSE
        self.contacts[ids] = 1.0
        self.torque[ids] = 0.0
        self.heading_ref[ids] = kin.heading(self.state[ids, _QPOS][:, 3:7])
        if self.config.push_interval_s > 0:
            self._next_push[ids] = self._rng.uniform(0.5, 1.0, len(ids)) * self.config.push_interval_s

    # step -------------------------------------------------------------------------------------
    def step(self, actions: np.ndarray):
        actions = np.clip(np.asarray(actions, dtype=np.float64), self.lower, self.upper)
        self._apply_pushes()
        late = np.arange(self.substeps)[None, :, None] < self.latency[:, None, None]
        control = np.where(late, self.last_action[:, None, :], actions[:, None, :])
        self._runner.rollout(self.models, self._datas, self.state, control,
                             nstep=self.substeps, state=self._out_state, sensordata=self._out_sensor)
        new_state = self._out_state[:, -1]
        # MuJoCo resets a diverging simulation itself (bad qacc/qvel warnings), which shows as
        # a clock that did not advance; also catch what it lets through
        expected_time = self.state[:, 0] + self.substeps * self.physics_dt
        unstable = (~np.all(np.isfinite(new_state), axis=1)
                    | (np.abs(new_state[:, 0] - expected_time) > 1e-6)
                    | (np.nan_to_num(np.abs(new_state[:, _QVEL]), nan=np.inf).max(axis=1) > 1e3))
        self.state[:] = np.where(unstable[:, None], self.state, new_state)
        touch = self._out_sensor[:, :, self._touch_adr]
        self.contacts = (np.mean(touch > self.config.contact_force, axis=1) >= 0.5).astype(np.float64)
        q, qd = self.state[:, _QPOS][:, 7:], self.state[:, _QVEL][:, 6:]
        self.torque = np.clip(self.kp * (actions - q) - self.kd * qd,
                              -robot.TORQUE_LIMIT, robot.TORQUE_LIMIT)
        prev_action = self.last_action
        self.last_action = actions
        self.steps += 1

        obs = self.observe()
        info: dict = {}
        record = self.step_record(obs) if (self.config.record or self.config.compute_reward) else None
        rew = np.zeros(self.num_envs)
        if self.config.compute_reward:
            rew = self._reward(record, prev_action, info)
            self.heading_ref = kin.follow_heading(self.heading_ref, kin.heading(obs["base_quat"]), self.control_dt)
        fell = self.fallen(obs)
        terminated = fell | unstable
        truncated = (self.steps >= self.max_steps) & ~terminated
        done = terminated | truncated
        info.update(fell=fell, unstable=unstable, done=done)
        if self.config.record:
            info["record"] = record
        ids = np.flatnonzero(done)
        if len(ids):
            self.reset_envs(ids)
            obs = self.observe()
        return obs, rew, terminated, truncated, info

    def _apply_pushes(self) -> None:
        if self.config.push_interval_s <= 0:
            return
        t = self.steps * self.control_dt
        due = np.flatnonzero(t >= self._next_push)
        if len(due) == 0:
            return
        angle = self._rng.uniform(0, 2 * np.pi, len(due))
        kick = self.config.push_speed * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        self.state[due, _QVEL.start:_QVEL.start + 2] += kick
        self._next_push[due] = t[due] + self.config.push_interval_s

    # observation ------------------------------------------------------------------------------
    def observe(self) -> dict[str, np.ndarray]:
        qpos, qvel = self.state[:, _QPOS], self.state[:, _QVEL]
        quat = qpos[:, 3:7]
        return {
            "time": self.steps * self.control_dt,
            "base_pos": qpos[:, 0:3].copy(),
            "base_quat": quat.copy(),
            "base_lin_vel": qvel[:, 0:3].copy(),
            "base_ang_vel": qvel[:, 3:6].copy(),
            "gravity": kin.gravity_in_base(quat),
            "joint_pos": qpos[:, 7:].copy(),
            "joint_vel": qvel[:, 6:].copy(),
            "last_action": self.last_action.copy(),
            "contacts": self.contacts.copy(),
        }

    def fallen(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        up_z = kin.up_axis_z(obs["base_quat"])
        return (obs["base_pos"][:, 2] < self.config.fall_height) | (up_z < self.config.fall_up_z)

    def step_record(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """What a trajectory keeps of the step just taken (see gaitpref.sim.record)."""
        return {
            "time": obs["time"], "qpos": self.state[:, _QPOS].copy(),
            "base_pos": obs["base_pos"], "base_quat": obs["base_quat"],
            "base_lin_vel": obs["base_lin_vel"], "base_ang_vel": obs["base_ang_vel"],
            "forward_velocity": kin.forward_velocity(obs["base_quat"], obs["base_lin_vel"]),
            "pitch": kin.pitch(obs["base_quat"]), "contacts": obs["contacts"],
            "joint_pos": obs["joint_pos"], "joint_vel": obs["joint_vel"],
            "action": self.last_action.copy(), "torque": self.torque.copy(),
        }

    def _reward(self, record: dict[str, np.ndarray], prev_action: np.ndarray, info: dict) -> np.ndarray:
        """r_omega for this step, each gait's pattern on the env's own clock (shift 0); the
        step's features and scaled terms go into `info` for learners and logging."""
        step = {k: v[:, None] for k, v in record.items()}  # a one-step trajectory per robot
        feats = RewardFeatures.from_record(step, _OWN_CLOCK, prev_action=prev_action[:, None],
                                           heading_ref=self.heading_ref)
        with torch.no_grad():
            terms = reward_terms(feats, torch.as_tensor(self.omega), self.config.reward_weights)
        info["features"] = feats
        info["reward_terms"] = {k: v[:, 0].numpy() for k, v in terms.items()}
        return sum(info["reward_terms"].values())

    def close(self) -> None:
        self._runner.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
