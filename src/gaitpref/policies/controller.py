"""A model-based, task-conditioned gait controller that needs no training.

A phase-based foot trajectory generator for the commanded gait (the same patterns as the
reward's), stride from the commanded velocity with a speed integral, body pitch from
leg-length differences plus attitude feedback, foot targets rotated by the measured attitude,
analytic leg IK, and load compensation (weight plus a forward drive force) for the soft
kp = 5 servos, with a feed-forward of their damping lag. Per gait: the trot's stroke leans
into the direction of travel and its feet come down early; the bound rocks its pitch with the
gait cycle (damping the pitch rate about that wave) and pushes forward with its rear pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitpref.policies import action_space, leg_ik
from gaitpref.robot import model as robot
from gaitpref.robot import kinematics as kin
from gaitpref.task.gaits import PATTERNS, gait_phase
from gaitpref.task.omega import GAITS, UPPER

_PATTERN_LIST = [PATTERNS[g] for g in GAITS]
_CYCLE = np.array([p.cycle_s for p in _PATTERN_LIST])
_STANCE = np.array([p.stance_ratio for p in _PATTERN_LIST])
_OFFSETS = np.array([p.offsets for p in _PATTERN_LIST])
_HIP_X = robot.HIP_POSITIONS[:, 0]
_HIP_Y = robot.HIP_POSITIONS[:, 1]
_HIP_R2 = _HIP_X**2 + _HIP_Y**2
_FRONT = np.array([1.0, 1.0, -1.0, -1.0])


@dataclass(frozen=True)
class ControllerConfig:
    # every numeric field but ramp_s takes a float (every gait) or a (trot, pace, bound)
    # tuple, see _per_gait: the gaits load the legs differently.
    # Pace's lift, yaw_torque_gain, drive_force(_backward), speed_force_gain and
    # swing_overshoot(_backward) retuned together by CMA-ES on the contract's seed statistic
    # over seeds 4, 5 and 13 (`tools/tune_controller.py pace ... --median --seeds 4,5,13`):
    # worst statistic margins over seeds 0-29 velocity 0.017 -> 0.038, agreement 0.032 ->
    # 0.048, yaw -0.006 -> 0.022, falls 1 -> 0 of 450 (its backward overshoot, -0.016 in the
    # search, set to 0)
    height: float | tuple[float, float, float] = (0.125, 0.122, 0.119)  # nominal foot depth below the hips
    crouch_at_max_pitch: float | tuple[float, float, float] = (0.0244, 0.02, 0.02)  # lower the body a little at pitch = +0.3 (nose up)
    # and at pitch = -0.3 (nose down): lower hips reach further forward within the hip stop,
    # which the front feet need when nose-down. Trot at -0.5 m/s / -0.3 rad: -0.16 -> -0.41
    # m/s with 0.045 (the same crouch nose-up cost agreement: 0.54 at -0.5 / +0.3)
    crouch_at_max_nose_down: float | tuple[float, float, float] = (0.0344, 0.02, 0.02)
    lift: float | tuple[float, float, float] = (0.0237, 0.0477, 0.0292)  # swing height per gait
    # fraction of the swing by which the foot's height profile ends early (see act). Trot:
    # misses 8 -> 6 on seeds 0 and 1 (the v = -0.25 row passes); pace and bound: no clear gain
    touchdown_early: float | tuple[float, float, float] = (0.169, 0.0, 0.0)
    # m of stroke shift per m/s of command (see act). Trot: misses 6 -> 4 / 3 on seeds 0 / 1,
    # +-0.5 m/s now reached except backward nose-down
    stroke_shift_per_speed: float | tuple[float, float, float] = (0.0479, 0.0, 0.0)
    ramp_s: float = 0.5  # ramp speed, pitch and lift in over this long after a reset
    speed_integral_gain: float = 3.0
    # m/s the integral may add to the stride. Trot: a longer commanded stride than the soft
    # servos can follow made it slower (limit 0.35: 7 misses), so its speed error is closed
    # with ground force instead (speed_force_gain); misses 4 -> 1 on seed 0, 3 -> 1 on seed 1
    speed_integral_limit: float | tuple[float, float, float] = (0.118, 0.439, 0.14)
    speed_feedback: float = 0.15  # foot placement per m/s of speed error
    lateral_feedback: float = 0.12  # foot placement per m/s of sideways drift
    pitch_feedback: float = 0.15  # leg length per rad of pitch error
    # leg length per rad/s of pitch rate, damping the bound's pitching while one pair is in
    # the air (falls 2 -> 1 on seed 0, 1 -> 0 on seed 1); not needed by trot. Pace rocks fore-aft
    # too at speed (the front and rear foot of a side touched down steps apart): a little
    # damping (with the roll-rate damping below) took pace misses 17 -> 0 over seeds 0-3
    pitch_rate_feedback: float | tuple[float, float, float] = (0.00179, 0.00252, 0.00514)
    pitch_integral_gain: float = 0.6
    # leg length per rad of roll. Not for pace: its body rocks onto each supporting pair by
    # design, and fighting that cost speed and rhythm (backward 0.34 -> 0.49 m/s, agreement
    # 0.65 -> 0.93 at -0.5 m/s / -0.3 rad with 0)
    roll_feedback: float | tuple[float, float, float] = (0.11, 0.0, 0.164)
    # leg length per rad/s of roll rate (left legs shorten while the left side rises): damps
    # the pace's cycle-to-cycle sideways rocking onto the supporting pair, which spread the
    # touchdowns over several steps at +-0.5 m/s. Sensitive: 0.003-0.004 added falls
    roll_rate_feedback: float | tuple[float, float, float] = (0.0, 0.00143, 0.0)
    # heading hold (omega has no turn: the heading at reset is kept). A turn-rate command
    # from the heading error, clipped, turns the stance feet's stroke about the body centre
    # (each stance foot sweeps with -(v + w x r)) and adds a yaw torque through the stance
    # feet's tangential ground forces (N m per rad/s of turn-rate error)
    heading_gain: float | tuple[float, float, float] = (4.0, 4.0, 2.0)  # rad/s of turn command per rad of heading error
    max_turn_rate: float | tuple[float, float, float] = (1.0, 1.0, 0.5)  # rad/s
    yaw_torque_gain: float | tuple[float, float, float] = (0.393, 0.622, 0.5)
    load_compensation: float = 1.5
    stance_width: float = 0.0
    # fraction of the body pitch the feet are kept gravity-vertical for: the hips' forward
    # range (hip >= -0.42 rad) cannot hold the feet under them at nose-down pitch
    pitch_compensation: float = 1.0
    foot_offset_x: float = 0.0
    # forward ground force shared by the stance feet, added to the load compensation: the soft
    # servos alone lag the stance sweep (foot travel about a third of the target's), so the
    # body was carried at about half the commanded speed
    # Bound: 18 with the rear push (the +0.25 m/s row was slow): misses 5 -> 2 over seeds 0-3
    # (17 and 20 each gave 6-7 and a fall: sensitive)
    drive_force: float | tuple[float, float, float] = (8.06, 9.61, 14.7)  # N per m/s, forward
    # added to drive_force when walking forward nose-down, in full at pitch -0.3 rad (scaled by
    # the commanded nose-down pitch): the front feet lack forward reach then (hip stop). Bound
    # 16 (8 at its -0.15 rad): +0.25 m/s / -0.15 rad speed +0.104 -> +0.175 on seed 0, misses
    # 2 -> 0 over seeds 0-3, 7 -> 5 over seeds 4-7 (falls unchanged). Sensitive: 8, 12 and 14
    # each left a miss on seeds 0-3 (4, 18 and 20 did not). Trot 6 (was 0): +0.5 m/s / -0.3 rad
    # was the trot's closest cell, 0.031 inside the speed tolerance (statistic over seeds 0-4);
    # with 6 the trot's worst velocity margin is 0.045 over seeds 0-29, the other figures as
    # they were (3 gave 0.044)
    drive_force_nose_down: float | tuple[float, float, float] = (6.0, 0.0, 15.1)
    # the same when walking backward (the knees point back: the legs push differently each
    # way). Trot: with the nose-down crouch, 16 N per m/s brings -0.5 m/s / -0.3 rad into
    # tolerance on seeds 0-2
    # Bound 11.0 (was 9.81): its one fall in seeds 0-29 (v=-0.25 p=-0.15, seed 10) gone, none
    # in seeds 0-59 (0-29 on an AMD EPYC), worst statistic margins velocity 0.055, agreement 0.086, yaw 0.028
    # (`tools/contract_margins.py 0-59 bound --statistic`). Swing height 0.027 did as well on
    # the contract but flipped a study cell's gait (excited, seed 2: the trot outscored the
    # forward bound); the backward drive leaves forward bounds as they were
    drive_force_backward: float | tuple[float, float, float] = (25.8, 9.37, 11.0)
    # N per m/s of speed error. Bound: 40 (and a 15 N per m/s forward drive) took its misses
    # 17 -> 13 over seeds 0-3 (the +0.25 m/s row gets closer to its speed), no falls
    speed_force_gain: float | tuple[float, float, float] = (44.0, 19.19, 45.9)
    # shift the body toward the feet that will carry it (pace: sideways, bound: fore-aft):
    # a pair alone cannot hold the body up unless it is under it. Fraction per gait.
    sway: float | tuple[float, float, float] = (0.0, 0.494, 0.561)
    # taken off sway in full at +0.5 m/s forward (scaled by forward speed). Pace 0.044: at +0.5
    # m/s level it fell in 2-3 of 60 seeds on an AMD EPYC (none on the machine it was tuned on),
    # spinning off its heading first; 0.45 sway there took falls to 0 of 60 seeds, while 0.45
    # at every speed cost the backward nose-up row its speed (margin 0.043 -> 0.000)
    sway_drop_at_max_forward_speed: float | tuple[float, float, float] = (0.0, 0.044, 0.0)
    sway_lead: float | tuple[float, float, float] = (0.25, 0.369, 0.25)  # cycles of anticipation: the body needs time to get there
    # the lagging swing foot lands short: pull its target forward mid-swing
    swing_overshoot: float | tuple[float, float, float] = (0.681, 0.335, 0.511)
    # the same when walking backward: the knees point back, so the backward swing is not the
    # forward one mirrored. Pace at -0.25 m/s: agreement 0.64-0.86 -> 0.84-0.92 with 0
    swing_overshoot_backward: float | tuple[float, float, float] = (0.617, 0.0, 0.53)
    # shorter stances at speed leave the soft servos more time to swing the leg through;
    # the contact pattern shifts a little (agreement costs about the same fraction). Not for
    # pace: there the shorter stance cut its speed (0.25 -> 0.13 m/s) rather than helping
    duty_drop_at_max_speed: float | tuple[float, float, float] = (0.0382, -0.00183, 0.101)
    # fraction of the kd/kp damping lag fed forward (see act). Pace: speed short 0.19 -> 0.06
    # (seed 1) and no falls; bound: no falls on seeds 0 and 1; trot: no clear gain
    velocity_feedforward: float | tuple[float, float, float] = (-0.00546, 0.305, 0.362)
    lead_s: float = 0.04  # targets lead the clock: the kd = 0.25 servos lag by about kd/kp
    # bound: a pitch oscillation at the gait cycle (rad amplitude) added to the pitch target,
    # nose-up peak at gait phase pitch_wave_peak (mid front swing: the front pair lifts from
    # 0.55), so the stance pair rocks the free end up instead of letting it drop; the
    # pitch-rate damping then acts on the rate relative to this wave (damping the absolute
    # rate: misses 2 -> 9 over seeds 0-3). 0.03 with the rear push below: misses 13 -> 2 over
    # seeds 0-3; peaks 0.65-0.7 or amplitudes >= 0.045 added falls
    pitch_wave: float | tuple[float, float, float] = (0.0, 0.0, 0.031)
    pitch_wave_peak: float = 0.75
    # fraction of the forward push (drive + speed force) carried by the rear stance feet alone
    # while any is down. Bound: the front pair's push pitches the nose down onto it; pushing
    # from the rear pair alone (with the wave) took misses 9 -> 5 over seeds 0-3
    rear_push: float | tuple[float, float, float] = (0.0, 0.0, 1.06)


def _per_gait(value, gait: np.ndarray) -> np.ndarray:
    """A config value for each robot: a float applies to every gait, a tuple is indexed by
    gait (trot, pace, bound) -- the gaits load the legs differently."""
    return np.asarray(value, dtype=np.float64)[gait] if np.ndim(value) else np.full(len(gait), float(value))


class GaitController:
    name = "controller"

    def __init__(self, config: ControllerConfig = ControllerConfig(), through_action_space: bool = True,
                 control_dt: float = robot.CONTROL_DT):
        """`through_action_space`: send the targets as the robot mapping of its gait's policy
        carries them (gaitpref.policies.action_space), so that what the controller does is what
        a policy in that action space could do; off only to measure the raw targets.
        `control_dt`: the period it is called at (its integrators and joint-speed estimate)."""
        self.config = config
        self.control_dt = float(control_dt)
        self.through_action_space = through_action_space
        self.lower, self.upper = robot.joint_limits()
        self._speed_i: np.ndarray | None = None
        self._pitch_i: np.ndarray | None = None
        self._prev_joints: np.ndarray | None = None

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
        cfg = self.config
        omega = np.atleast_2d(np.asarray(omega, dtype=np.float64))
        t = np.asarray(observation["time"], dtype=np.float64)
        n = len(t)
        quat = observation["base_quat"]
        self._heading = kin.heading(quat)
        self._state(n, t < 1e-9)
        gait = np.argmax(omega[:, 2:5], axis=1)

        def g(name: str) -> np.ndarray:
            return _per_gait(getattr(cfg, name), gait)

        ramp = np.clip(t / cfg.ramp_s, 0.0, 1.0)
        v_cmd = omega[:, 0] * ramp
        pitch_cmd = omega[:, 1] * ramp
        dt = self.control_dt

        v_meas = kin.forward_velocity(quat, observation["base_lin_vel"])
        v_lat = kin.lateral_velocity(quat, observation["base_lin_vel"])
        pitch_meas = kin.pitch(quat)
        roll_meas = kin.roll(quat)
        self._speed_i = np.clip(self._speed_i + g("speed_integral_gain") * (v_cmd - v_meas) * dt * (ramp > 0.5),
                                -g("speed_integral_limit"), g("speed_integral_limit"))
        self._pitch_i = np.clip(self._pitch_i + g("pitch_integral_gain") * (pitch_cmd - pitch_meas) * dt,
                                -0.15, 0.15)

        # phase of each leg in the commanded gait
        cycle = _CYCLE[gait]
        speed_fraction = v_cmd / UPPER[0]  # of the task space's top speed: the speed-scaled settings' unit
        stance_ratio = _STANCE[gait] - g("duty_drop_at_max_speed") * np.abs(speed_fraction)
        phase = gait_phase(t, gait, g("lead_s"))
        leg_phase = np.mod(phase[:, None] + _OFFSETS[gait], 1.0)  # (N, 4)
        in_stance = leg_phase < stance_ratio[:, None]
        stance_progress = np.clip(leg_phase / stance_ratio[:, None], 0, 1)
        swing_progress = np.clip((leg_phase - stance_ratio[:, None]) / (1 - stance_ratio[:, None]), 0, 1)

        # heading hold: a turn-rate command from the heading error (wrapped to +-pi)
        heading_error = np.mod(self._heading - self._heading_ref + np.pi, 2 * np.pi) - np.pi
        turn_cmd = np.clip(-g("heading_gain") * heading_error, -g("max_turn_rate"), g("max_turn_rate")) * ramp
        yaw_rate = -np.sum(observation["gravity"] * observation["base_ang_vel"], axis=1)  # world z

        # stride: the foot travels v * stance time backwards while on the ground, and sideways
        # by the turn (w x r) about the body centre
        v_eff = v_cmd + self._speed_i
        stance_time = (cycle * stance_ratio)[:, None]
        stride = v_eff[:, None] * stance_time - turn_cmd[:, None] * _HIP_Y * stance_time
        stride_y = turn_cmd[:, None] * _HIP_X * stance_time
        placement = (g("speed_feedback") * (v_meas - v_cmd))[:, None]
        overshoot = np.where(v_cmd < 0, g("swing_overshoot_backward"), g("swing_overshoot"))
        smooth = 0.5 - 0.5 * np.cos(np.pi * swing_progress)
        x_stance = stride / 2 - stride * stance_progress
        x_swing = (-stride / 2 + (stride + placement) * smooth
                   + overshoot[:, None] * stride * np.sin(np.pi * swing_progress))
        x = np.where(in_stance, x_stance, x_swing) + g("foot_offset_x")[:, None]
        y_turn = np.where(in_stance, stride_y / 2 - stride_y * stance_progress, -stride_y / 2 + stride_y * smooth)
        # centre the stroke behind the hips when walking forward and ahead of them when walking
        # backward: the body leans into its direction of travel. A forward shift takes
        # forward reach, which a nose-down body lacks (hip stop): fade it out toward -0.3 rad
        shift = -g("stroke_shift_per_speed") * v_cmd
        shift = np.where(shift > 0, shift * np.clip(1.0 + pitch_cmd / 0.3, 0.0, 1.0), shift)
        x = x + shift[:, None]
        # the foot's natural place is 18 mm outboard of its hip (the default pose)
        y = ((g("lateral_feedback") * v_lat)[:, None] + robot.SIDE * (robot.FOOT_OUTBOARD + g("stance_width")[:, None])
             + y_turn)
        support = self._support_centroid(phase + g("sway_lead"), gait, stance_ratio)  # (N, 2)
        sway = ((g("sway") - g("sway_drop_at_max_forward_speed") * np.clip(speed_fraction, 0.0, None)) * ramp)[:, None]
        x = x - sway * support[:, 0:1]
        y = y - sway * support[:, 1:2]

        lift = (g("lift") * np.clip(t / (0.5 * cfg.ramp_s), 0, 1))[:, None]
        crouch = np.where(pitch_cmd < 0, g("crouch_at_max_nose_down"), g("crouch_at_max_pitch")) * np.abs(pitch_cmd) / 0.3
        pitch_target = pitch_cmd + self._pitch_i  # the integral trims steady pitch bias
        # the bound's pitch wave (see ControllerConfig.pitch_wave) and its rate, for the damping
        wave_arg = 2 * np.pi * (phase - g("pitch_wave_peak") + 0.25)
        wave_amp = g("pitch_wave") * ramp
        pitch_target = pitch_target + wave_amp * np.sin(wave_arg)
        wave_rate = wave_amp * 2 * np.pi / cycle * np.cos(wave_arg)
        height = (g("height") - crouch)[:, None] + _HIP_X * np.sin(pitch_target)[:, None]
        height = height + (g("pitch_feedback") * (pitch_target - pitch_meas))[:, None] * _FRONT
        # pitch-rate damping through the same front/rear leg-length difference (the free
        # joint's angular velocity is in the body frame; nose up is -y)
        pitch_rate = -observation["base_ang_vel"][:, 1]
        height = height - (g("pitch_rate_feedback") * (pitch_rate - wave_rate))[:, None] * _FRONT
        height = height - (g("roll_feedback") * roll_meas)[:, None] * robot.SIDE
        roll_rate = observation["base_ang_vel"][:, 0]  # body x: + = left side rising
        height = height - (g("roll_rate_feedback") * roll_rate)[:, None] * robot.SIDE
        # the lagging servos put the foot down late (0.08 s behind the pattern): finish the
        # height profile early so the foot meets the ground when its stance begins
        lift_progress = np.clip(swing_progress / (1.0 - g("touchdown_early")[:, None]), 0.0, 1.0)
        z = -height + np.where(in_stance, 0.0, lift * np.sin(np.pi * lift_progress))

        # foot targets are world-aligned (gravity-vertical); express them in the base frame
        foot_world = np.stack([x, y, z], axis=-1)  # (N, 4, 3), heading frame
        rot = self._attitude(roll_meas, g("pitch_compensation") * pitch_meas)  # (N, 3, 3) heading-frame -> base
        foot_base = np.einsum("nij,nlj->nli", rot, foot_world)
        joints = leg_ik.foot_ik(foot_base)

        # load compensation: share the weight among the feet meant to be on the ground
        n_stance = np.maximum(in_stance.sum(axis=1, keepdims=True), 1)
        force_world = np.zeros((n, 4, 3))
        force_world[..., 2] = np.where(in_stance, robot.MASS * 9.81 / n_stance, 0.0)
        # the ground pushing the feet forward pushes the body forward
        nose_down = np.clip(-pitch_cmd, 0.0, None) / 0.3
        drive = np.where(v_cmd < 0, g("drive_force_backward"),
                         g("drive_force") + g("drive_force_nose_down") * nose_down)
        push = drive * v_cmd + g("speed_force_gain") * (v_cmd - v_meas)
        # the bound's rear pair carries the push alone while it is down (see rear_push)
        rear = in_stance & (_FRONT < 0)
        n_rear = np.maximum(rear.sum(axis=1, keepdims=True), 1)
        share = g("rear_push")[:, None] * rear.any(axis=1, keepdims=True)
        force_world[..., 0] = push[:, None] * ((1 - share) * in_stance / n_stance + share * rear / n_rear)
        # a yaw torque from the turn-rate error, as tangential forces z x r on the stance feet
        torque_z = g("yaw_torque_gain") * turn_cmd
        lever2 = np.sum(in_stance * _HIP_R2, axis=1, keepdims=True)
        tangential = (torque_z[:, None] * in_stance / np.maximum(lever2, 1e-6))
        force_world[..., 0] += -tangential * _HIP_Y
        force_world[..., 1] += tangential * _HIP_X
        force_base = np.einsum("nij,nlj->nli", rot, force_world)
        # the soft servos sag under load: lead each target by the torque that holds the load
        offsets = leg_ik.holding_torques(joints, force_base) / robot.KP * g("load_compensation")[:, None, None]
        # the servos' damping (kd) resists every joint motion: lead the target by kd/kp times
        # the joint speed of the IK targets (backward difference). The difference also carries
        # the change of the attitude/speed feedback terms, a derivative action on them: a clean
        # central difference of the plan alone was worse (pace 5 falls, bound 3 on seed 0)
        if self._prev_joints is None or self._prev_joints.shape != joints.shape:
            self._prev_joints = joints.copy()
        fresh = t < 1e-9
        self._prev_joints[fresh] = joints[fresh]
        joint_speed = (joints - self._prev_joints) / dt
        self._prev_joints = joints.copy()
        feedforward = g("velocity_feedforward")[:, None] * robot.KD / robot.KP * joint_speed
        targets = joints + offsets.reshape(n, 12) + feedforward
        if self.through_action_space:
            targets = action_space.through(targets, gait, self.lower, self.upper)
        return targets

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
        nose-up pitch and left-up roll."""
        cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        # base = R_y(-pitch) R_x(roll) applied to heading frame -> base-to-heading matrix B;
        # we need B^T. Nose up = rotation about -y; left side up = rotation about -x.
        one, zero = np.ones_like(cp), np.zeros_like(cp)
        ry = np.stack([np.stack([cp, zero, -sp], -1), np.stack([zero, one, zero], -1),
                       np.stack([sp, zero, cp], -1)], -2)  # about -y by pitch (body->heading)
        rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cr, -sr], -1),
                       np.stack([zero, sr, cr], -1)], -2)  # about -x by roll (body->heading)
        body_to_heading = ry @ rx
        return np.transpose(body_to_heading, (0, 2, 1))
