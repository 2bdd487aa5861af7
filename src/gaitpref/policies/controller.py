"""A model-based, task-conditioned gait controller that needs no training.

A phase-based foot trajectory generator for the commanded gait (the same patterns as the
reward's), stride from the commanded velocity with a speed integral, body pitch from
leg-length differences plus attitude feedback, foot targets rotated by the measured attitude,
analytic leg IK, and load compensation (weight plus a forward drive force) for the soft
kp = 5 servos, with a feed-forward of their damping lag. Per gait: the trot's stroke leans
into the direction of travel and its feet come down early; the bound rocks its pitch with the
gait cycle (damping the pitch rate about that wave) and pushes forward with its rear pair.

`act` runs in stages, each a method below: the commands and measurements (`_commands`), each
leg's phase (`_phase`), heading hold (`_heading_hold`), the stride (`_stride`), the sway toward
the supporting feet (`_sway`), the height profile (`_height`), leg IK, the load compensation
(`_load_offsets`) and the damping-lag feed-forward (`_feedforward`). Each setting of
`ControllerConfig` and how it was tuned: docs/controller.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from types import SimpleNamespace

import numpy as np

from gaitpref.errors import ConfigError
from gaitpref.policies import action_space, leg_ik
from gaitpref.robot import kinematics as kin
from gaitpref.robot import model as robot
from gaitpref.task.gaits import PATTERNS, gait_phase
from gaitpref.task.omega import GAITS, PITCH_BOUNDS, VELOCITY_BOUNDS

_PATTERN_LIST = [PATTERNS[g] for g in GAITS]
_CYCLE = np.array([p.cycle_s for p in _PATTERN_LIST])
_STANCE = np.array([p.stance_ratio for p in _PATTERN_LIST])
_OFFSETS = np.array([p.offsets for p in _PATTERN_LIST])
_HIP_X = robot.HIP_POSITIONS[:, 0]
_HIP_Y = robot.HIP_POSITIONS[:, 1]
_HIP_R2 = _HIP_X**2 + _HIP_Y**2
_FRONT = np.array([1.0, 1.0, -1.0, -1.0])
_REAR = _FRONT < 0
# the task space's top speed and pitch: the units of the speed- and pitch-scaled settings
MAX_SPEED = VELOCITY_BOUNDS[1]
MAX_PITCH = PITCH_BOUNDS[1]

PerGait = float | tuple[float, float, float]  # one value for every gait, or (trot, pace, bound)


@dataclass(frozen=True)
class ControllerConfig:
    """The controller's settings: every one but `ramp_s` one number or a (trot, pace, bound)
    tuple (the gaits load the legs differently). Units and each setting's tuning record:
    docs/controller.md."""

    height: PerGait = (0.125, 0.122, 0.119)  # m, nominal foot depth below the hips (docs/controller.md#height)
    # m lower at pitch +0.3 rad (docs/controller.md#crouch_at_max_pitch)
    crouch_at_max_pitch: PerGait = (0.0244, 0.02, 0.02)
    # m lower at pitch -0.3 rad (docs/controller.md#crouch_at_max_nose_down)
    crouch_at_max_nose_down: PerGait = (0.0344, 0.02, 0.02)
    lift: PerGait = (0.0237, 0.0477, 0.0292)  # m, swing height (docs/controller.md#lift)
    touchdown_early: PerGait = (0.169, 0.0, 0.0)  # share of the swing (docs/controller.md#touchdown_early)
    rear_touchdown_extra: PerGait = 0.0  # share of the swing (docs/controller.md#rear_touchdown_extra)
    rear_lead: PerGait = 0.0  # cycles (docs/controller.md#rear_lead)
    stroke_shift_per_speed: PerGait = (0.0479, 0.0, 0.0)  # m per m/s (docs/controller.md#stroke_shift_per_speed)
    ramp_s: float = 0.5  # s (docs/controller.md#ramp_s)
    speed_integral_gain: PerGait = 3.0  # 1/s (docs/controller.md#speed_integral_gain)
    speed_integral_limit: PerGait = (0.118, 0.439, 0.14)  # m/s (docs/controller.md#speed_integral_limit)
    speed_feedback: PerGait = 0.15  # m per m/s of speed error (docs/controller.md#speed_feedback)
    lateral_feedback: PerGait = 0.12  # m per m/s of drift (docs/controller.md#lateral_feedback)
    pitch_feedback: PerGait = 0.15  # m per rad (docs/controller.md#pitch_feedback)
    pitch_rate_feedback: PerGait = (0.00179, 0.00252, 0.00514)  # m per rad/s (docs/controller.md#pitch_rate_feedback)
    pitch_integral_gain: PerGait = 0.6  # 1/s (docs/controller.md#pitch_integral_gain)
    pitch_integral_limit: PerGait = 0.15  # rad (docs/controller.md#pitch_integral_limit)
    roll_feedback: PerGait = (0.11, 0.0, 0.164)  # m per rad (docs/controller.md#roll_feedback)
    roll_rate_feedback: PerGait = (0.0, 0.00143, 0.0)  # m per rad/s (docs/controller.md#roll_rate_feedback)
    heading_gain: PerGait = (4.0, 4.0, 2.0)  # rad/s per rad (docs/controller.md#heading_gain)
    max_turn_rate: PerGait = (1.0, 1.0, 0.5)  # rad/s (docs/controller.md#max_turn_rate)
    yaw_rate_feedback: PerGait = 0.0  # rad/s per rad/s (docs/controller.md#yaw_rate_feedback)
    yaw_torque_gain: PerGait = (0.393, 0.622, 0.5)  # N m per rad/s (docs/controller.md#yaw_torque_gain)
    load_compensation: PerGait = 1.5  # share of the holding torque (docs/controller.md#load_compensation)
    stance_width: PerGait = 0.0  # m (docs/controller.md#stance_width)
    pitch_compensation: PerGait = 1.0  # share of the pitch (docs/controller.md#pitch_compensation)
    foot_offset_x: PerGait = 0.0  # m (docs/controller.md#foot_offset_x)
    drive_force: PerGait = (8.06, 9.61, 14.7)  # N per m/s (docs/controller.md#drive_force)
    drive_force_nose_down: PerGait = (6.0, 0.0, 15.1)  # N per m/s (docs/controller.md#drive_force_nose_down)
    drive_force_backward: PerGait = (25.8, 9.37, 11.0)  # N per m/s (docs/controller.md#drive_force_backward)
    speed_force_gain: PerGait = (44.0, 19.19, 45.9)  # N per m/s (docs/controller.md#speed_force_gain)
    sway: PerGait = (0.0, 0.494, 0.561)  # share (docs/controller.md#sway)
    # share (docs/controller.md#sway_drop_at_max_forward_speed)
    sway_drop_at_max_forward_speed: PerGait = (0.0, 0.044, 0.0)
    sway_lead: PerGait = (0.25, 0.369, 0.25)  # cycles (docs/controller.md#sway_lead)
    swing_overshoot: PerGait = (0.681, 0.335, 0.511)  # share of the stride (docs/controller.md#swing_overshoot)
    # share of the stride (docs/controller.md#swing_overshoot_backward)
    swing_overshoot_backward: PerGait = (0.617, 0.0, 0.53)
    # stance ratio (docs/controller.md#duty_drop_at_max_speed)
    duty_drop_at_max_speed: PerGait = (0.0382, -0.00183, 0.101)
    # share of kd/kp (docs/controller.md#velocity_feedforward)
    velocity_feedforward: PerGait = (-0.00546, 0.305, 0.362)
    lead_s: PerGait = 0.04  # s (docs/controller.md#lead_s)
    pitch_wave: PerGait = (0.0, 0.0, 0.031)  # rad (docs/controller.md#pitch_wave)
    pitch_wave_peak: PerGait = 0.75  # gait phase (docs/controller.md#pitch_wave_peak)
    rear_push: PerGait = (0.0, 0.0, 1.06)  # share (docs/controller.md#rear_push)

    def validate(self) -> "ControllerConfig":
        """Every setting a finite number, or three (one per gait); ramp_s > 0."""
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if (f.name == "ramp_s" and isinstance(value, tuple)) or len(values) not in (1, len(GAITS)) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
                raise ConfigError(f"controller setting {f.name} must be a finite number"
                                  f"{'' if f.name == 'ramp_s' else ' or one per gait (trot, pace, bound)'}, got {value!r}")
        if not self.ramp_s > 0:
            raise ConfigError(f"controller setting ramp_s must be > 0 s, got {self.ramp_s!r}")
        return self

    def per_gait_table(self) -> tuple[tuple[str, ...], np.ndarray]:
        """The per-gait settings' names and their (settings, 3) table, a number repeated for every gait."""
        names = tuple(f.name for f in fields(self) if f.name != "ramp_s")
        rows = [np.asarray(v, dtype=np.float64) if np.ndim(v := getattr(self, n)) else np.full(len(GAITS), float(v))
                for n in names]
        return names, np.stack(rows)


def _rotate(rot: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """rot (N, 3, 3) applied to each leg's vector (x, y, z), (N, 4) each -> (N, 4, 3).
    Written out rather than through einsum (a small einsum costs 0.1 ms; this runs twice a
    control step), summed x, y, z in order: what numpy's einsum did on `_attitude`'s
    transposed view (on a C-ordered matrix it sums x + z first), so every trajectory stays bit
    for bit what it was."""
    r = rot[:, None]
    return np.stack([(r[..., i, 0] * x + r[..., i, 1] * y) + r[..., i, 2] * z for i in range(3)], axis=-1)


class GaitController:
    name = "controller"

    def __init__(self, config: ControllerConfig = ControllerConfig(), through_action_space: bool = True,
                 control_dt: float = robot.CONTROL_DT):
        """`through_action_space`: send the targets as the robot mapping of its gait's policy
        carries them (gaitpref.policies.action_space), so that what the controller does is what
        a policy in that action space could do; off only to measure the raw targets.
        `control_dt`: the period it is called at (its integrators and joint-speed estimate)."""
        self.config = config.validate()
        self._names, self._table = config.per_gait_table()
        self.control_dt = float(control_dt)
        self.through_action_space = through_action_space
        self.lower, self.upper = robot.joint_limits()
        self._speed_i: np.ndarray | None = None
        self._pitch_i: np.ndarray | None = None
        self._prev_joints: np.ndarray | None = None

    def settings(self, gait: np.ndarray) -> SimpleNamespace:
        """Each per-gait setting for each robot, resolved once: name -> (N,) array."""
        return SimpleNamespace(**dict(zip(self._names, self._table[:, gait])))

    def _state(self, n: int, new_episode: np.ndarray) -> None:
        if self._speed_i is None or len(self._speed_i) != n:
            self._speed_i = np.zeros(n)
            self._pitch_i = np.zeros(n)
            self._heading_ref = np.zeros(n)
            new_episode = np.ones(n, dtype=bool)
        self._speed_i[new_episode] = 0.0
        self._pitch_i[new_episode] = 0.0
        self._heading_ref[new_episode] = self._heading[new_episode]

    def act(self, observation: dict[str, np.ndarray], omega: np.ndarray) -> np.ndarray:
        c = self._commands(observation, omega)
        self._phase(c)
        self._heading_hold(c)
        x, y = self._stride(c)
        x, y = self._sway(c, x, y)
        z = self._height(c, observation)
        # foot targets are world-aligned (gravity-vertical); express them in the base frame
        c.rot = self._attitude(c.roll_meas, c.s.pitch_compensation * c.pitch_meas)  # (N, 3, 3) heading-frame -> base
        foot_base = _rotate(c.rot, x, y, z)
        joints = leg_ik.foot_ik(foot_base)
        targets = joints + self._load_offsets(c, joints).reshape(c.n, 12) + self._feedforward(c, joints)
        if self.through_action_space:
            targets = action_space.through(targets, c.gait, self.lower, self.upper)
        return targets

    # the stages -------------------------------------------------------------------------------
    def _commands(self, observation: dict[str, np.ndarray], omega: np.ndarray) -> SimpleNamespace:
        """The commands ramped in since the reset, the measured state, and the speed and
        pitch integrals stepped on."""
        omega = np.atleast_2d(np.asarray(omega, dtype=np.float64))
        t = np.asarray(observation["time"], dtype=np.float64)
        quat = observation["base_quat"]
        self._heading = kin.heading(quat)
        self._state(len(t), t < 1e-9)
        gait = np.argmax(omega[:, 2:5], axis=1)
        s = self.settings(gait)
        ramp = np.clip(t / self.config.ramp_s, 0.0, 1.0)
        c = SimpleNamespace(t=t, n=len(t), gait=gait, s=s, ramp=ramp, dt=self.control_dt,
                            v_cmd=omega[:, 0] * ramp, pitch_cmd=omega[:, 1] * ramp,
                            v_meas=kin.forward_velocity(quat, observation["base_lin_vel"], self._heading),
                            v_lat=kin.lateral_velocity(quat, observation["base_lin_vel"], self._heading),
                            pitch_meas=kin.pitch(quat), roll_meas=kin.roll(quat),
                            ang_vel=observation["base_ang_vel"])
        self._speed_i = np.clip(self._speed_i + s.speed_integral_gain * (c.v_cmd - c.v_meas) * c.dt * (ramp > 0.5),
                                -s.speed_integral_limit, s.speed_integral_limit)
        self._pitch_i = np.clip(self._pitch_i + s.pitch_integral_gain * (c.pitch_cmd - c.pitch_meas) * c.dt,
                                -s.pitch_integral_limit, s.pitch_integral_limit)
        return c

    @staticmethod
    def _phase(c: SimpleNamespace) -> None:
        """Each leg's phase in the commanded gait, its stance ratio shortened at speed."""
        s = c.s
        c.cycle = _CYCLE[c.gait]
        c.speed_fraction = c.v_cmd / MAX_SPEED
        c.stance_ratio = _STANCE[c.gait] - s.duty_drop_at_max_speed * np.abs(c.speed_fraction)
        c.phase = gait_phase(c.t, c.gait, s.lead_s)
        rear_lead = s.rear_lead[:, None] * _REAR
        leg_phase = np.mod(c.phase[:, None] + _OFFSETS[c.gait] + rear_lead, 1.0)  # (N, 4)
        c.in_stance = leg_phase < c.stance_ratio[:, None]
        c.stance_progress = np.clip(leg_phase / c.stance_ratio[:, None], 0, 1)
        c.swing_progress = np.clip((leg_phase - c.stance_ratio[:, None]) / (1 - c.stance_ratio[:, None]), 0, 1)

    def _heading_hold(self, c: SimpleNamespace) -> None:
        """A turn-rate command from the heading's error off its value at the reset and from the
        measured yaw rate."""
        heading_error = kin.wrap(self._heading - self._heading_ref)
        yaw_rate = c.ang_vel[:, 2]  # the gyro's, as the robot measures it (body z)
        turn = -c.s.heading_gain * heading_error - c.s.yaw_rate_feedback * yaw_rate
        c.turn_cmd = np.clip(turn, -c.s.max_turn_rate, c.s.max_turn_rate) * c.ramp

    def _stride(self, c: SimpleNamespace) -> tuple[np.ndarray, np.ndarray]:
        """Foot x and y: the foot travels v * stance time backwards while on the ground, and
        sideways by the turn (w x r) about the body centre; the swing returns it."""
        s = c.s
        v_eff = c.v_cmd + self._speed_i
        stance_time = (c.cycle * c.stance_ratio)[:, None]
        stride = v_eff[:, None] * stance_time - c.turn_cmd[:, None] * _HIP_Y * stance_time
        stride_y = c.turn_cmd[:, None] * _HIP_X * stance_time
        placement = (s.speed_feedback * (c.v_meas - c.v_cmd))[:, None]
        overshoot = np.where(c.v_cmd < 0, s.swing_overshoot_backward, s.swing_overshoot)
        smooth = 0.5 - 0.5 * np.cos(np.pi * c.swing_progress)
        x_stance = stride / 2 - stride * c.stance_progress
        x_swing = (-stride / 2 + (stride + placement) * smooth
                   + overshoot[:, None] * stride * np.sin(np.pi * c.swing_progress))
        x = np.where(c.in_stance, x_stance, x_swing) + s.foot_offset_x[:, None]
        y_turn = np.where(c.in_stance, stride_y / 2 - stride_y * c.stance_progress, -stride_y / 2 + stride_y * smooth)
        # the stroke leans into the direction of travel, the forward shift fading out nose-down
        shift = -s.stroke_shift_per_speed * c.v_cmd
        shift = np.where(shift > 0, shift * np.clip(1.0 + c.pitch_cmd / MAX_PITCH, 0.0, 1.0), shift)
        x = x + shift[:, None]
        # the foot's natural place is 18 mm outboard of its hip (the default pose)
        y = ((s.lateral_feedback * c.v_lat)[:, None] + robot.SIDE * (robot.FOOT_OUTBOARD + s.stance_width[:, None])
             + y_turn)
        return x, y

    def _sway(self, c: SimpleNamespace, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The body shifted toward the feet that will carry it (the feet move the other way)."""
        s = c.s
        support = self._support_centroid(c.phase + s.sway_lead, c.gait, c.stance_ratio)  # (N, 2)
        sway = ((s.sway - s.sway_drop_at_max_forward_speed * np.clip(c.speed_fraction, 0.0, None)) * c.ramp)[:, None]
        return x - sway * support[:, 0:1], y - sway * support[:, 1:2]

    def _height(self, c: SimpleNamespace, observation: dict[str, np.ndarray]) -> np.ndarray:
        """Foot z: the leg lengths that pitch the body (with the bound's wave), attitude and
        rate feedback, and the swing's lift, finished early for the servos' lag."""
        s, t = c.s, c.t
        lift = (s.lift * np.clip(t / (0.5 * self.config.ramp_s), 0, 1))[:, None]
        crouch = np.where(c.pitch_cmd < 0, s.crouch_at_max_nose_down, s.crouch_at_max_pitch) * np.abs(c.pitch_cmd) / MAX_PITCH
        pitch_target = c.pitch_cmd + self._pitch_i  # the integral trims steady pitch bias
        wave_arg = 2 * np.pi * (c.phase - s.pitch_wave_peak + 0.25)
        wave_amp = s.pitch_wave * c.ramp
        pitch_target = pitch_target + wave_amp * np.sin(wave_arg)
        wave_rate = wave_amp * 2 * np.pi / c.cycle * np.cos(wave_arg)
        height = (s.height - crouch)[:, None] + _HIP_X * np.sin(pitch_target)[:, None]
        height = height + (s.pitch_feedback * (pitch_target - c.pitch_meas))[:, None] * _FRONT
        # pitch-rate damping through the same front/rear leg-length difference (the free
        # joint's angular velocity is in the body frame; nose up is -y)
        pitch_rate = -c.ang_vel[:, 1]
        height = height - (s.pitch_rate_feedback * (pitch_rate - wave_rate))[:, None] * _FRONT
        height = height - (s.roll_feedback * c.roll_meas)[:, None] * robot.SIDE
        roll_rate = c.ang_vel[:, 0]  # body x: + = left side rising
        height = height - (s.roll_rate_feedback * roll_rate)[:, None] * robot.SIDE
        touchdown_early = np.clip(s.touchdown_early[:, None] + s.rear_touchdown_extra[:, None] * _REAR, 0.0, 0.9)
        lift_progress = np.clip(c.swing_progress / (1.0 - touchdown_early), 0.0, 1.0)
        return -height + np.where(c.in_stance, 0.0, lift * np.sin(np.pi * lift_progress))

    @staticmethod
    def _load_offsets(c: SimpleNamespace, joints: np.ndarray) -> np.ndarray:
        """(N, 4, 3) target leads for the load the soft servos sag under: the weight shared
        among the stance feet, the forward push (drive and speed force, the bound's rear pair
        alone while it is down) and a yaw torque from the turn command."""
        s, in_stance = c.s, c.in_stance
        n_stance = np.maximum(in_stance.sum(axis=1, keepdims=True), 1)
        force_z = np.where(in_stance, robot.MASS * robot.GRAVITY / n_stance, 0.0)
        nose_down = np.clip(-c.pitch_cmd, 0.0, None) / MAX_PITCH
        drive = np.where(c.v_cmd < 0, s.drive_force_backward, s.drive_force + s.drive_force_nose_down * nose_down)
        push = drive * c.v_cmd + s.speed_force_gain * (c.v_cmd - c.v_meas)
        rear = in_stance & _REAR
        n_rear = np.maximum(rear.sum(axis=1, keepdims=True), 1)
        share = s.rear_push[:, None] * rear.any(axis=1, keepdims=True)
        force_x = push[:, None] * ((1 - share) * in_stance / n_stance + share * rear / n_rear)
        # the yaw torque as tangential forces z x r on the stance feet
        torque_z = s.yaw_torque_gain * c.turn_cmd
        lever2 = np.sum(in_stance * _HIP_R2, axis=1, keepdims=True)
        tangential = (torque_z[:, None] * in_stance / np.maximum(lever2, 1e-6))
        force_x = force_x + -tangential * _HIP_Y
        force_y = 0.0 + tangential * _HIP_X
        force_base = _rotate(c.rot, force_x, force_y, force_z)
        return leg_ik.holding_torques(joints, force_base) / robot.KP * s.load_compensation[:, None, None]

    def _feedforward(self, c: SimpleNamespace, joints: np.ndarray) -> np.ndarray:
        """The servos' damping (kd) resists every joint motion: lead the target by kd/kp times
        the joint speed of the IK targets (a backward difference, see docs/controller.md)."""
        if self._prev_joints is None or self._prev_joints.shape != joints.shape:
            self._prev_joints = joints.copy()
        fresh = c.t < 1e-9
        self._prev_joints[fresh] = joints[fresh]
        joint_speed = (joints - self._prev_joints) / c.dt
        self._prev_joints = joints.copy()
        return c.s.velocity_feedforward[:, None] * robot.KD / robot.KP * joint_speed

    @staticmethod
    def _support_centroid(phase: np.ndarray, gait: np.ndarray, stance_ratio: np.ndarray) -> np.ndarray:
        """Where (x, y, relative to the body centre) the feet on the ground will be, weighting
        each leg smoothly by how deep into its stance it is."""
        leg_phase = np.mod(phase[:, None] + _OFFSETS[gait], 1.0)
        centred = np.mod(leg_phase - stance_ratio[:, None] / 2 + 0.5, 1.0) - 0.5  # 0 mid-stance
        weight = 0.5 + 0.5 * np.cos(2 * np.pi * centred)
        weight = weight / weight.sum(axis=1, keepdims=True)
        return weight @ robot.HIP_POSITIONS[:, :2]

    @staticmethod
    def _attitude(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
        """Rotation taking heading-frame vectors into the base frame for a body at the given
        nose-up pitch and left-up roll: B^T for the body-to-heading B = R_y(pitch) R_x(roll)
        (nose up turns about -y, left side up about -x), each filled in place."""
        cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        ry = np.zeros(cp.shape + (3, 3))
        ry[:, 0, 0], ry[:, 0, 2], ry[:, 1, 1], ry[:, 2, 0], ry[:, 2, 2] = cp, -sp, 1.0, sp, cp
        rx = np.zeros(cp.shape + (3, 3))
        rx[:, 0, 0], rx[:, 1, 1], rx[:, 1, 2], rx[:, 2, 1], rx[:, 2, 2] = 1.0, cr, -sr, sr, cr
        body_to_heading = ry @ rx
        return np.transpose(body_to_heading, (0, 2, 1))
