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

from dataclasses import dataclass, field

import numpy as np
import torch

from gaitpref.errors import ConfigError
from gaitpref.robot import model as robot
from gaitpref.robot import kinematics as kin
from gaitpref.sim.physics import QPOS, QVEL, RobotBatch, fallen, first_push_times, servo_torque
from gaitpref.task.gaits import GAITS
from gaitpref.task.reward import RewardFeatures, RewardWeights, reward_terms

OBS_KEYS = ("time", "base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "gravity",
            "joint_pos", "joint_vel", "last_action", "contacts")

_OWN_CLOCK = {g: 0.0 for g in GAITS}  # the gait patterns' phase is the env's clock: shift 0


@dataclass(frozen=True)
class Randomisation:
    """Domain randomisation, drawn per robot at every reset (pupper-v3.md section 6 lists the
    robot's own training ranges; all off by default): floor friction, whole-robot mass, base
    centre-of-mass shift (m, x and y, uniform within +-), servo kp and kd scales, and an action
    latency of up to `max_latency_s` (whole physics steps) during which the previous targets
    still apply. A `nominal_share` of resets draws none of them: the robot as its description
    gives it, where the harness and the contract measure."""

    friction_range: tuple[float, float] = (1.0, 1.0)
    mass_range: tuple[float, float] = (1.0, 1.0)
    com_shift: float = 0.0
    kp_range: tuple[float, float] = (1.0, 1.0)
    kd_range: tuple[float, float] = (1.0, 1.0)
    max_latency_s: float = 0.0
    nominal_share: float = 0.0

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
        if not 0 <= self.nominal_share <= 1:
            raise ConfigError(f"{where}.nominal_share must be in [0, 1], got {self.nominal_share}")
        if self.com_shift < 0:
            raise ConfigError(f"{where}.com_shift must be >= 0, got {self.com_shift}")
        if not 0 <= self.max_latency_s <= robot.CONTROL_DT:
            raise ConfigError(f"{where}.max_latency_s must be in [0, {robot.CONTROL_DT}] (one control step), "
                              f"got {self.max_latency_s}")
        return self


NOMINAL = Randomisation()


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
        self.num_envs = n = int(num_envs)
        self.config = config
        self.control_dt = float(config.control_dt)
        self.substeps = int(config.substeps)
        if not (self.control_dt > 0 and self.substeps >= 1):
            raise ConfigError(f"control_dt must be > 0 and substeps >= 1, got {config.control_dt}, {config.substeps}")
        self.physics_dt = self.control_dt / self.substeps
        self.max_steps = int(round(config.episode_seconds / self.control_dt))
        self._rng = np.random.default_rng(seed)
        self.randomised = config.randomisation.active
        # one model per robot when randomised: its parameters are redrawn at each of its resets
        self.physics = RobotBatch(n, self.physics_dt, per_robot_models=self.randomised, nthread=config.nthread)
        self.model, self.models = self.physics.model, self.physics.models
        self.kp = np.full((n, 1), robot.KP)
        self.kd = np.full((n, 1), robot.KD)
        self.latency = np.zeros(n, dtype=np.int64)  # physics steps
        self.lower, self.upper = self.physics.lower, self.physics.upper
        if config.board_limits:
            self.lower, self.upper = self.lower + robot.BOARD_SOFT_MARGIN, self.upper - robot.BOARD_SOFT_MARGIN
        self.omega = np.tile(np.array([0.0, 0.0, 1.0, 0.0, 0.0]), (n, 1))
        self.steps = np.zeros(n, dtype=np.int64)
        self.last_action = np.tile(robot.DEFAULT_POSE, (n, 1))
        self.contacts = np.zeros((n, 4))
        self.torque = np.zeros((n, 12))
        self.heading_ref = np.zeros(n)  # the course reference (kinematics.follow_heading)
        self._next_push = np.full(n, np.inf)

    @property
    def state(self) -> np.ndarray:
        """(num_envs, nstate) MuJoCo FULLPHYSICS states (gaitpref.sim.physics.QPOS, QVEL)."""
        return self.physics.state

    # configuration ----------------------------------------------------------------------------
    def _randomise(self, ids: np.ndarray) -> None:
        c = self.config.randomisation
        for i in ids:
            # the draw only when asked for, so that runs without it keep their random stream
            ranges = NOMINAL if c.nominal_share > 0 and self._rng.random() < c.nominal_share else c
            kp_scale, kd_scale = self.physics.randomise(i, self._rng, ranges)
            self.kp[i] = robot.KP * kp_scale
            self.kd[i] = robot.KD * kd_scale
            self.physics.set_gains(i, self.kp[i], self.kd[i])
            self.latency[i] = 0
            if ranges.max_latency_s > 0:
                max_steps = min(int(round(ranges.max_latency_s / self.physics_dt)), self.substeps)
                self.latency[i] = self._rng.integers(0, max_steps + 1)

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
        """Start new episodes for robots `ids`: their randomisation redrawn, standing in the
        default pose (plus joint noise), feet just touching, at rest."""
        if self.randomised:
            self._randomise(ids)
        self.physics.standing_start(ids, self._rng, self.config.init_noise)
        self.steps[ids] = 0
        self.last_action[ids] = robot.DEFAULT_POSE
        self.contacts[ids] = 1.0
        self.torque[ids] = 0.0
        self.heading_ref[ids] = kin.heading(self.state[ids, QPOS][:, 3:7])
        if self.config.push_interval_s > 0:
            self._next_push[ids] = first_push_times(self._rng, len(ids), self.config.push_interval_s)

    # step -------------------------------------------------------------------------------------
    def step(self, actions: np.ndarray):
        actions = np.clip(np.asarray(actions, dtype=np.float64), self.lower, self.upper)
        self._apply_pushes()
        late = np.arange(self.substeps)[None, :, None] < self.latency[:, None, None]
        unstable = self.physics.step(np.where(late, self.last_action[:, None, :], actions[:, None, :]))
        self.contacts = self.physics.contacts(self.config.contact_force)
        q, qd = self.state[:, QPOS][:, 7:], self.state[:, QVEL][:, 6:]
        self.torque = servo_torque(self.kp, self.kd, actions, q, qd)
        prev_action = self.last_action
        self.last_action = actions
        self.steps += 1

        obs = self.observe()
        info: dict = {}
        record = None
        if self.config.record or self.config.compute_reward:
            heading = kin.heading(obs["base_quat"])
            record = self.step_record(obs, heading)
        rew = np.zeros(self.num_envs)
        if self.config.compute_reward:
            rew = self._reward(record, prev_action, info, heading)
            self.heading_ref = kin.follow_heading(self.heading_ref, heading, self.control_dt)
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
        """Each robot is pushed `push_interval_s` after its last push (its first, a random
        share of the interval after its reset: `first_push_times`)."""
        if self.config.push_interval_s <= 0:
            return
        t = self.steps * self.control_dt
        due = np.flatnonzero(t >= self._next_push)
        if len(due) == 0:
            return
        self.physics.kick(due, self._rng, self.config.push_speed)
        self._next_push[due] = t[due] + self.config.push_interval_s

    # observation ------------------------------------------------------------------------------
    def observe(self) -> dict[str, np.ndarray]:
        body = self.physics.observe()
        return {"time": self.steps * self.control_dt,
                **{k: body[k] for k in ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel")},
                "gravity": kin.gravity_in_base(body["base_quat"]),
                "joint_pos": body["joint_pos"], "joint_vel": body["joint_vel"],
                "last_action": self.last_action.copy(), "contacts": self.contacts.copy()}

    def fallen(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return fallen(obs["base_pos"][:, 2], obs["base_quat"], self.config.fall_height, self.config.fall_up_z)

    def step_record(self, obs: dict[str, np.ndarray], heading: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """What a trajectory keeps of the step just taken (see gaitpref.sim.record)."""
        return self.physics.record(obs, obs["time"], obs["contacts"], self.last_action.copy(), self.torque.copy(),
                                   heading)

    def _reward(self, record: dict[str, np.ndarray], prev_action: np.ndarray, info: dict,
                heading: np.ndarray) -> np.ndarray:
        """r_omega for this step, each gait's pattern on the env's own clock (shift 0); the
        step's features and scaled terms go into `info` for learners and logging."""
        step = {k: v[:, None] for k, v in record.items()}  # a one-step trajectory per robot
        feats = RewardFeatures.from_record(step, _OWN_CLOCK, prev_action=prev_action[:, None],
                                           heading_ref=self.heading_ref, heading=heading[:, None])
        with torch.no_grad():
            terms = reward_terms(feats, torch.as_tensor(self.omega), self.config.reward_weights)
        info["features"] = feats
        info["reward_terms"] = {k: v[:, 0].numpy() for k, v in terms.items()}
        return sum(info["reward_terms"].values())

    def close(self) -> None:
        self.physics.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
