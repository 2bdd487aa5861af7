"""The Pupper v3's neural_controller loop, run on exported policy JSONs in the MuJoCo model.

Each robot runs what the real one runs after `switch_controllers` activates its controller
(ros2_ws/src/neural_controller/src/neural_controller.cpp @ 11b6d52, pupper-v3.md 3-4):

- controller manager at 520 Hz; the controller's `update` interpolates the joint targets
  linearly from the pose at activation to `default_joint_pos` over `init_duration` with
  init_kps 7.5 / init_kds 0.25, then runs the policy on every 10th tick (52 Hz, 19.23 ms);
  commands hold in between;
- at each policy tick it writes the newest frame's slots 0..23 (body angular velocity from
  the IMU, gravity R^T (0, 0, -1) from the IMU orientation, the /cmd_vel command vx, vy, yaw
  rate, the /cmd_pose "desired world z in the body frame", joint angles minus default),
  clips all 36 H entries to +-observation_limit (NaN is an error), runs the network, rotates
  the buffer right by 36 (frame 0 newest), writes u x fade into the newest frame's last-action
  slots 24..35, and sends clamp(default + fade u action_scale, lower, upper) with kp, kd
  (x gain_multiplier); fade = min(time since init_duration / fade_in_duration, 1). The buffer
  starts as zeros with gravity z = -1 in every frame;
- tilt e-stop: -g_z < cos(max_body_angle) sets kp 0 and kd estop_kd for good (a fall here).

The physics is gaitpref.sim.physics's, the training env's own (state, standing start,
randomisation, gains, stepping and its checks, contacts, pushes, step records, the fall
test); what runs on it here is the robot's controller, written from its source.

The robot's hardware around it, as its training or its board models it:
- physics: 5 steps of 3.846 ms (1/260 s) per 19.23 ms (1/52 s) policy tick, the MJCF's solver
  otherwise (its 4 ms timestep would not divide the tick); the startup interpolation is applied at every
  other 520 Hz tick (each physics step);
- latency as the robot's training draws it, independently at every policy tick
  (pupperv3-mjx `sample_lagged_value`, ai/rl/conf latency_distribution [0.2, 0.8],
  imu_latency_distribution [0.5, 0.5]): the motors get the previous tick's target with
  p = 0.8; the IMU reading (angular velocity and orientation together) is the previous tick's
  with p = 0.5;
- the control board (control_board_hardware_interface.cpp `copy_actuator_commands`, limits from
  pupper_v3_description/description/components.xacro): kp clamped to [0, 10], kd to [0, 1],
  and with kp > 0 the target to the soft limits, 0.1 rad inside the model's ranges.

Records are gaitpref.sim.record's, one entry per policy tick (dt = 1/52 s), from the first
tick after the fade-in (a robot that fell earlier keeps its ticks from the first policy tick).
A record ends at a fall, as rollout_batch's do. Conditions (pushes, randomisation, fall
thresholds, contact threshold, joint noise at start) are read from an EnvConfig, so that
`nominal`, `pushes` and `randomised` mean what they mean in gaitpref.train.evaluate; pushes
start once the fade-in is over.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from gaitpref.deploy.commands import RobotCommand, desired_up_from_quaternion, policy_file, robot_command
from gaitpref.deploy.policy_json import (FRAME, NUM_JOINTS, ControllerParams, PolicyJsonError, RobotPolicy,
                                         load_policy)
from gaitpref.errors import GaitprefError
from gaitpref.robot import frame as slots
from gaitpref.robot import model as robot
from gaitpref.sim.physics import QPOS, QVEL, RobotBatch, assemble_records, first_push_times, servo_torque
from gaitpref.sim.vec_env import EnvConfig


class HarnessError(GaitprefError):
    """The controller loop hit what makes the robot's controller return ERROR (e.g. NaN)."""


@dataclass(frozen=True)
class Latency:
    """Probability, at each policy tick, that the motors get the previous tick's target and
    that the IMU reading is the previous tick's (0, 0: no latency)."""

    action: float = 0.8
    imu: float = 0.5

    def validate(self) -> "Latency":
        if not (0 <= self.action <= 1 and 0 <= self.imu <= 1):
            raise GaitprefError(f"latency probabilities must be in [0, 1], got {self.action:g}, {self.imu:g}")
        return self


NO_LATENCY = Latency(0.0, 0.0)


@dataclass(frozen=True)
class HarnessConfig:
    substeps: int = 5  # physics steps per policy tick
    latency: Latency = field(default_factory=Latency)
    board_limits: bool = True
    env: EnvConfig = field(default_factory=lambda: EnvConfig(episode_seconds=1e9, compute_reward=False))
    nthread: int = 0  # 0: $GAITPREF_SIM_THREADS, else 2


def _quat_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices, body to world."""
    w, x, y, z = (quat_wxyz[:, i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)


class ControllerLoop:
    """N robots in lockstep, robot i running policies[i] under commands[i]."""

    def __init__(self, policies: Sequence[RobotPolicy], commands: Sequence[RobotCommand],
                 config: HarnessConfig = HarnessConfig(), seed: int = 0):
        if len(policies) != len(commands) or not policies:
            raise GaitprefError("one policy and one command per robot, at least one robot")
        timing = {(p.params.update_rate_hz, p.params.repeat_action, p.params.init_duration,
                   p.params.fade_in_duration) for p in policies}
        if len(timing) != 1:
            raise GaitprefError("all robots' controllers must share one timing (rate, repeat_action, durations)")
        self.params = policies[0].params
        if self.params.repeat_action % config.substeps:
            raise GaitprefError(f"repeat_action {self.params.repeat_action} is not a multiple of "
                                f"{config.substeps} physics steps")
        self.policies, self.commands, self.config = list(policies), list(commands), config
        self.n = n = len(policies)
        self.rng = np.random.default_rng(seed)
        self.tick_dt = 1.0 / self.params.update_rate_hz
        self.policy_dt = self.params.policy_dt
        self.physics_dt = self.policy_dt / config.substeps
        self.ticks_per_step = self.params.repeat_action // config.substeps

        self.physics = RobotBatch(n, self.physics_dt, per_robot_models=True, nthread=config.nthread)
        self.base_model, self.models = self.physics.model, self.physics.models
        self.kp_scale = np.ones(n)
        self.kd_scale = np.ones(n)
        self._randomise()
        self.soft_lower = self.physics.lower + robot.BOARD_SOFT_MARGIN
        self.soft_upper = self.physics.upper - robot.BOARD_SOFT_MARGIN
        self.physics.standing_start(range(n), self.rng, config.env.init_noise)

        # per-robot controller state
        self.groups: dict[int, list[int]] = {}
        for i, p in enumerate(self.policies):
            self.groups.setdefault(id(p), []).append(i)
        self.history = max(p.history for p in self.policies)
        self.obs = [self._initial_buffer(p) for p in self.policies]
        self.default = np.stack([p.default_joint_pos for p in self.policies])
        self.scales = np.stack([p.action_scales for p in self.policies])
        self.lower = np.stack([p.lower for p in self.policies])
        self.upper = np.stack([p.upper for p in self.policies])
        self.kps = np.stack([p.kps for p in self.policies]) * self.params.gain_multiplier
        self.kds = np.stack([p.kds for p in self.policies]) * self.params.gain_multiplier
        self.use_imu = np.array([p.use_imu for p in self.policies])
        self.command3 = np.array([[c.cmd_vel["linear"]["x"], c.cmd_vel["linear"]["y"], c.cmd_vel["angular"]["z"]]
                                  for c in commands])
        self.desired_up = np.stack([desired_up_from_quaternion(c.cmd_pose["orientation"]) for c in commands])
        self.estop = np.zeros(n, dtype=bool)
        self.target = self.joint_pos().copy()  # what the motors hold
        self.gains = np.zeros((n, 2, NUM_JOINTS))
        self._prev_imu: tuple[np.ndarray, np.ndarray] | None = None
        self.contacts = np.ones((n, 4))
        self._next_push = np.full(n, np.inf)

    # setup ------------------------------------------------------------------------------------
    def _randomise(self) -> None:
        """The condition's randomisation, drawn once per robot: the same quantities and ranges
        as gaitpref.sim.vec_env's (gaitpref.sim.physics.RobotBatch.randomise), the motors' kp
        and kd scaling what is commanded."""
        c = self.config.env.randomisation
        if not c.active:
            return
        for i in range(self.n):
            self.kp_scale[i], self.kd_scale[i] = self.physics.randomise(i, self.rng, c)

    def _initial_buffer(self, policy: RobotPolicy) -> np.ndarray:
        obs = np.zeros(FRAME * policy.history, dtype=np.float32)
        obs[slots.GRAVITY_Z::FRAME] = -1.0  # kGravityZIndx in every frame (on_activate)
        return obs

    @property
    def state(self) -> np.ndarray:
        return self.physics.state

    # state ------------------------------------------------------------------------------------
    def joint_pos(self) -> np.ndarray:
        return self.physics.joint_pos()

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        """(orientation wxyz, body angular velocity); identity and zeros where use_imu is false
        (what a hardware description without the IMU reports)."""
        quat = self.state[:, QPOS][:, 3:7].copy()
        gyro = self.state[:, QVEL][:, 3:6].copy()  # a free joint's angular velocity is in the body frame
        quat[~self.use_imu] = (1.0, 0.0, 0.0, 0.0)
        gyro[~self.use_imu] = 0.0
        return quat, gyro

    # physics ----------------------------------------------------------------------------------
    def _set_gains(self, kp: np.ndarray, kd: np.ndarray) -> None:
        """What the motors do with the commanded gains: the board's clamp, then the (possibly
        randomised) motor's own scale."""
        if self.config.board_limits:
            kp, kd = np.clip(kp, 0, robot.BOARD_KP_MAX), np.clip(kd, 0, robot.BOARD_KD_MAX)
        kp = kp * self.kp_scale[:, None]
        kd = kd * self.kd_scale[:, None]
        self.gains = np.stack([kp, kd], axis=1)
        for i in range(self.n):
            self.physics.set_gains(i, kp[i], kd[i])

    def _board_targets(self, target: np.ndarray) -> np.ndarray:
        if not self.config.board_limits:
            return target
        clipped = np.clip(target, self.soft_lower, self.soft_upper)
        return np.where(self.gains[:, 0] > 0, clipped, target)

    def _step(self, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Physics for control (N, nstep, 12); returns (unstable, contacts over the last policy tick)."""
        unstable = self.physics.step(control)
        return unstable, self.physics.contacts(self.config.env.contact_force, last_steps=self.config.substeps)

    # the controller ---------------------------------------------------------------------------
    def startup(self) -> np.ndarray:
        """The move to the default pose (init_duration at init gains); returns unstable.
        The first policy tick is the first 520 Hz tick at or after init_duration, rounded up
        to a physics step."""
        init_pos = self.joint_pos().copy()
        n_steps = int(np.ceil(self.params.init_duration / self.tick_dt / self.ticks_per_step - 1e-9))
        self.first_tick = n_steps * self.ticks_per_step
        t = np.arange(n_steps) * self.ticks_per_step * self.tick_dt  # the tick at each step's start
        a = np.clip(t / self.params.init_duration, 0, 1)[None, :, None]
        targets = init_pos[:, None, :] * (1 - a) + self.default[:, None, :] * a
        self._set_gains(np.array([self.params.init_kps] * self.n), np.array([self.params.init_kds] * self.n))
        control = np.stack([self._board_targets(targets[:, j]) for j in range(n_steps)], axis=1)
        self.target = control[:, -1].copy()
        unstable, self.contacts = self._step(control)
        return unstable

    def policy_tick(self, m: int) -> np.ndarray:
        """Policy tick m (0 = the first after the startup move): observe, infer, command, then
        one tick (1/52 s) of physics. Returns unstable."""
        time = (self.first_tick + m * self.params.repeat_action) * self.tick_dt
        fade = min(max(time - self.params.init_duration, 0.0) / self.params.fade_in_duration, 1.0)
        quat, gyro = self.imu()
        if self.config.latency.imu > 0 and self._prev_imu is not None:
            late = self.rng.random(self.n) < self.config.latency.imu
            cur = (quat, gyro)
            quat = np.where(late[:, None], self._prev_imu[0], quat)
            gyro = np.where(late[:, None], self._prev_imu[1], gyro)
            self._prev_imu = cur
        else:
            self._prev_imu = (quat, gyro)
        gravity = np.einsum("nji,j->ni", _quat_matrix(quat), np.array([0.0, 0.0, -1.0]))
        self.estop |= -gravity[:, 2] < np.cos(self.params.max_body_angle)
        frame = np.concatenate([gyro, gravity, self.command3, self.desired_up,
                                self.joint_pos() - self.default], axis=1).astype(np.float32)
        u = np.zeros((self.n, NUM_JOINTS))
        limit = np.float32(self.params.observation_limit)
        for ids in self.groups.values():
            policy = self.policies[ids[0]]
            obs = np.stack([self.obs[i] for i in ids])
            obs[:, slots.MEASURED] = frame[ids]
            obs = np.clip(obs, -limit, limit)
            if np.isnan(obs).any():
                raise HarnessError(f"observation contains NaN (robot {ids[int(np.isnan(obs).any(axis=1).argmax())]}, "
                                   f"tick {m}); the controller returns ERROR")
            u[ids] = policy.forward(obs)
            obs = np.roll(obs, FRAME, axis=1)  # std::rotate right by 36: frame 0 is the newest
            obs[:, slots.LAST_ACTION] = np.float32(fade) * u[ids].astype(np.float32)
            for j, i in enumerate(ids):
                self.obs[i] = obs[j]
        target = np.clip(fade * u * self.scales + self.default, self.lower, self.upper)
        if np.isnan(target).any():
            raise HarnessError(f"a joint target is NaN at tick {m}; the controller returns ERROR")
        kp, kd = self.kps.copy(), self.kds.copy()
        kp[self.estop], kd[self.estop] = 0.0, self.params.estop_kd
        target[self.estop] = 0.0
        self._set_gains(kp, kd)
        target = self._board_targets(target)
        applied = target
        if self.config.latency.action > 0:
            late = (self.rng.random(self.n) < self.config.latency.action) & ~self.estop
            applied = np.where(late[:, None], self.target, target)
        self.target = target
        self._push(time - self.params.init_duration - self.params.fade_in_duration)
        control = np.repeat(applied[:, None, :], self.config.substeps, axis=1)
        unstable, self.contacts = self._step(control)
        self.applied = applied
        return unstable

    def _push(self, t_after_fade: float) -> None:
        """Pushes from the end of the fade-in on, every `push_interval_s` on each robot's own
        schedule (its first a random share of the interval in: `first_push_times`)."""
        env = self.config.env
        if env.push_interval_s <= 0 or t_after_fade < 0:
            return
        if np.isinf(self._next_push).all():
            self._next_push[:] = first_push_times(self.rng, self.n, env.push_interval_s, start=t_after_fade)
        due = np.flatnonzero(t_after_fade >= self._next_push)
        if len(due):
            self.physics.kick(due, self.rng, env.push_speed)
            self._next_push[due] += env.push_interval_s

    def record_step(self, time: float) -> dict[str, np.ndarray]:
        body = self.physics.observe()
        torque = servo_torque(self.gains[:, 0], self.gains[:, 1], self.applied, body["joint_pos"], body["joint_vel"])
        return self.physics.record(body, np.full(self.n, time), self.contacts.copy(), self.applied.copy(), torque)

    def fallen(self) -> np.ndarray:
        env = self.config.env
        return self.physics.fallen(env.fall_height, env.fall_up_z) | self.estop

    def close(self) -> None:
        self.physics.close()


def run(policies: Sequence[RobotPolicy], commands: Sequence[RobotCommand], seconds: float,
        config: HarnessConfig = HarnessConfig(), seed: int = 0) -> list[dict[str, np.ndarray]]:
    """Activate each robot's controller and run it for the startup move, the fade-in and
    `seconds` more; one gaitpref record per robot (see the module docstring)."""
    loop = ControllerLoop(policies, commands, config, seed)
    n = loop.n
    try:
        unstable = loop.startup()
        ended_unstable = unstable.copy()
        fell = loop.fallen() & ~unstable
        alive = ~(fell | unstable)
        n_fade = int(np.ceil(loop.params.fade_in_duration / loop.policy_dt - 1e-9))
        n_ticks = n_fade + int(round(seconds / loop.policy_dt))
        steps: list[dict[str, np.ndarray]] = []
        length = np.zeros(n, dtype=np.int64)
        for m in range(n_ticks):
            if not alive.any():
                break
            unstable = loop.policy_tick(m)
            t = (loop.first_tick + (m + 1) * loop.params.repeat_action) * loop.tick_dt
            steps.append(loop.record_step(t))
            length[alive] = m + 1
            now_fell = loop.fallen() & alive & ~unstable
            fell |= now_fell
            ended_unstable |= unstable & alive
            alive &= ~(now_fell | unstable)
    finally:
        loop.close()
    start = np.where(length > n_fade, n_fade, 0)
    return assemble_records(steps, start, length, loop.policy_dt, [c.omega for c in commands], fell,
                            ended_unstable, estop=loop.estop)


def load_policies(path: Path | str, gaits: Sequence[str], params: ControllerParams = ControllerParams()
                  ) -> dict[str, RobotPolicy]:
    """gait -> checked policy: from an export directory (policy_<gait>.json each), or one
    JSON file run for every gait asked for (e.g. the robot's own published trot policy)."""
    path = Path(path)
    if path.is_file():
        policy = load_policy(path, params)
        return {g: policy for g in gaits}
    if not path.is_dir():
        raise PolicyJsonError(f"--pupper-json {str(path)!r} is neither a policy JSON nor an export directory")
    missing = [policy_file(g) for g in gaits if not (path / policy_file(g)).is_file()]
    if missing:
        raise PolicyJsonError(f"{str(path)!r} lacks {', '.join(missing)} (write them with "
                              f"`gaitpref export CHECKPOINT --format pupper --out {path}`)")
    return {g: load_policy(path / policy_file(g), params) for g in gaits}


def json_runner(policies: dict[str, RobotPolicy], latency: Latency = Latency(), board_limits: bool = True):
    """A gaitpref.train.evaluate runner: each omega on its gait's policy, through the robot's
    commands for that omega, under the condition's EnvConfig."""
    latency = latency.validate()

    def run_batch(omegas, seconds, seed, env):
        deployed = [o.deployed() for o in omegas]
        config = HarnessConfig(latency=latency, board_limits=board_limits, env=env)
        return run([policies[o.gait] for o in deployed], [robot_command(o) for o in deployed], seconds, config, seed)

    return run_batch
