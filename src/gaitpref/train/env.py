"""The training environment of the robot-format gait policies: rsl-rl's VecEnv over
PupperVecEnv, seen as the robot sees it.

- The actor reads what the robot's neural_controller builds (gaitpref.policies.pupper): the
  36-float frame history, newest first, plus the gait one-hot, with the robot's training
  noise (uniform +-0.1 rad/s angular velocity, +-0.05 gravity, re-normalised, +-0.05 rad joint
  angles, +-0.01 last action) and IMU latency (with probability `imu_latency_p` angular
  velocity and gravity are one step old: drawn per episode, or per step as on the robot,
  `latency_draw`). Action latency: with probability `action_latency_p` per step the motors
  get the previous step's targets (the robot's one-tick delay), and up to a fraction of a
  step by the env's randomisation (`[env.randomisation]`, with the robot's domain
  randomisation).
- The critic also reads privileged state: forward and lateral velocity, pitch, roll, height,
  foot contacts, the tracking errors, the commanded gait's clock (sin, cos) and the heading's
  drift off its course reference (the reward's heading term): the teacher holds its heading
  from the true heading, which no actor input shows, so under PPO that knowledge is the
  critic's alone (an asymmetric actor-critic).
- Actions are pre-tanh network outputs z: u = tanh(z) and the joint targets are
  clamp(default + scale u, lower, upper) as on the robot, with each gait's action space
  (gaitpref.policies.action_space; `spaces`, the ones the run's checkpoint declares).
- omega is drawn per episode (the gait by `gait_odds`, one-hot; velocity and pitch uniform
  in that gait's envelope, gaitpref.task.envelope, or, for `grid_fraction` of draws, from
  its grid's values) and its velocity and pitch again mid-episode (every `omega_resample_s`
  on average), the command then moving to the new values at most `command_rate` (m/s and
  rad per second): a jump from -0.5 to +0.5 m/s toppled the gait controller itself (trot fell
  in 19 of 50 nominal episodes with jumps, none without).
- Reward: the env's r_omega terms, the gait term measured as the contract and the harness
  score it (gaitpref.task.gaits.RunningGaitMatch: each gait's pattern at the whole-run best
  phase shift since the first second, not the env's clock, which the policy never sees; each
  step earns its own agreement at that shift, so a rhythm off the pattern's rate earns less
  and less), minus `fall_penalty` at a fall, plus `gait_bonus` x the commanded gait's
  agreement minus the best other gait's (all four feet down agrees with every gait alike:
  standing still earns no bonus), and `velocity_bonus` x exp(-((v - omega_v) / sigma)^2),
  `pitch_bonus` and `heading_bonus` alike for the pitch's and the heading's errors, all
  times `reward_scale`; each term logged as reward/<name>.
- The env resets finished robots in the same step; their new omegas are drawn here.
- `teacher_targets()` gives the gait controller's targets for the current state (DAgger).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from tensordict import TensorDict

from gaitpref.policies import action_space, pupper
from gaitpref.policies.action_space import ACTION_SPACES, ActionSpace
from gaitpref.robot import frame as slots
from gaitpref.robot import kinematics as kin
from gaitpref.robot import model as robot
from gaitpref.sim.vec_env import EnvConfig, PupperVecEnv
from gaitpref.task.gaits import RunningGaitMatch, gait_phase
from gaitpref.task.envelope import GRID_STEPS, envelope_table
from gaitpref.task.omega import GAITS
from gaitpref.task.reward import RewardWeights
from gaitpref.train.config import TrainConfig

try:  # rsl-rl's abstract base; the adapter works without it (duck typing) in case it is absent
    from rsl_rl.env import VecEnv as _RslVecEnv
except ImportError:  # pragma: no cover
    _RslVecEnv = object

# forward & lateral velocity, pitch, roll, height, contacts (4), errors (2), clock (2), heading
# off the course reference (1): what the actor cannot observe, for the critic's values
PRIVILEGED_DIM = 14
# a grid draw's velocity and pitch, as fractions of the gait's reach: the grid's velocity steps
# for both (for pitch they include the half steps between its grid values)
GRID_DRAWS = np.array(GRID_STEPS)
SETTLE_S = 1.0  # tracking statistics skip the first second of an episode (as gaitpref.rollout)
# the robot's training observation noise, uniform +- (pupper-v3.md section 6)
NOISE = {"ang_vel": 0.1, "gravity": 0.05, "joint": 0.05, "last_action": 0.01}


class PupperTrainEnv(_RslVecEnv):
    def __init__(self, config: TrainConfig, seed: int | None = None,
                 spaces: dict[str, ActionSpace] = ACTION_SPACES, teacher=None):
        """`teacher`: what `teacher_targets` asks (anything with the gait controller's `act`);
        None: the gait controller with the config's `[dagger] teacher` settings."""
        self.config = config
        self.spaces = dict(spaces)
        e = config.env
        seed = config.seed if seed is None else seed
        weights = dataclasses.replace(RewardWeights(), gait=0.0)  # the gait term is the contract's measure, here
        env_cfg = EnvConfig(episode_seconds=e.episode_seconds, push_interval_s=e.push_interval_s,
                            push_speed=e.push_speed, randomisation=e.randomisation, reward_weights=weights,
                            record=True, control_dt=e.control_dt, substeps=e.substeps,
                            board_limits=e.board_limits)
        self.env = PupperVecEnv(config.num_envs, env_cfg, seed=seed)
        self.num_envs = n = config.num_envs
        self.num_actions = robot.NUM_JOINTS
        self.max_episode_length = self.env.max_steps
        self.device = "cpu"
        self.cfg = dataclasses.asdict(e)
        self.history = config.policy.history
        self.gait_weight = RewardWeights().gait
        self._rng = np.random.default_rng(seed + 1)
        self.lower, self.upper = self.env.lower, self.env.upper
        self.omega = self.sample_omega(n)
        self.command_goal = self.omega[:, :2].copy()  # where a mid-episode change is heading
        self.env.set_omega(self.omega)
        self._obs, _ = self.env.reset(seed=seed)
        self.last_u = np.zeros((n, robot.NUM_JOINTS))
        self.frames = pupper.empty_history(n, self.history)
        self.imu_lagged = np.zeros(n, dtype=bool)
        self._prev_imu = np.zeros((n, 6))
        self._prev_targets = np.tile(robot.DEFAULT_POSE, (n, 1))  # what a delayed step applies
        self.dt = self.env.control_dt
        self.gait_match = RunningGaitMatch(n, self.dt)
        self._teacher = teacher
        self._start_episodes(np.arange(n))
        self._push_frames()
        self.episode_length_buf = torch.zeros(n, dtype=torch.long)
        self.stats = EpisodeStats()

    # omega ------------------------------------------------------------------------------------
    def sample_omega(self, n: int, gait: np.ndarray | None = None) -> np.ndarray:
        """n omegas: the gait by `gait_odds` (or as given, indices), velocity and pitch within its envelope."""
        rng, frac = self._rng, self.config.env.grid_fraction
        odds = np.asarray(self.config.env.gait_odds, dtype=np.float64)
        gait = rng.choice(3, n, p=odds / odds.sum()) if gait is None else np.asarray(gait)
        reach = envelope_table()[gait]  # (n, 2): max speed, max pitch
        fraction = [np.where(rng.random(n) < frac, rng.choice(GRID_DRAWS, n), rng.uniform(-1.0, 1.0, n))
                    for _ in range(2)]
        return np.column_stack([fraction[0] * reach[:, 0], fraction[1] * reach[:, 1], np.eye(3)[gait]])

    def _resample_mid_episode(self) -> None:
        interval = self.config.env.omega_resample_s
        if interval <= 0:
            return
        ids = np.flatnonzero(self._rng.random(self.num_envs) < self.dt / interval)
        if len(ids):
            self.command_goal[ids] = self.sample_omega(len(ids), self.gait_index()[ids])[:, :2]
        step = np.asarray(self.config.env.command_rate) * self.dt
        self.omega[:, :2] += np.clip(self.command_goal - self.omega[:, :2], -step, step)
        self.env.set_omega(self.omega)

    # observations -----------------------------------------------------------------------------
    def _start_episodes(self, ids: np.ndarray) -> None:
        """Robots `ids` begin an episode (the env reset them): the robot's initial buffer, a
        zero last action, and this episode's IMU latency (its first frame is not lagged onto
        the last episode's). Their first frame is pushed with everyone's (`_push_frames`)."""
        self.frames[ids] = pupper.empty_history(len(ids), self.history)
        self.last_u[ids] = 0.0
        self.imu_lagged[ids] = self._rng.random(len(ids)) < self.config.env.imu_latency_p
        self._prev_targets[ids] = robot.DEFAULT_POSE  # the reset pose
        self._prev_imu[ids] = np.concatenate([self._obs["base_ang_vel"][ids], self._obs["gravity"][ids]], axis=1)
        self.gait_match.reset(ids)

    def _push_frames(self) -> None:
        """The newest frame, as the robot would measure it, onto each robot's history: once
        per control step for every robot (the robot pushes one frame per inference)."""
        obs, n = self._obs, self.num_envs
        imu_now = np.concatenate([obs["base_ang_vel"], obs["gravity"]], axis=1)
        if self.config.env.latency_draw == "step":
            self.imu_lagged = self._rng.random(n) < self.config.env.imu_latency_p
        imu = np.where(self.imu_lagged[:, None], self._prev_imu, imu_now)
        self._prev_imu = imu_now
        frame = pupper.robot_frames({**obs, "base_ang_vel": imu[:, :3], "gravity": imu[:, 3:]},
                                    self.omega, self.last_u)
        if self.config.env.obs_noise:
            level = self.config.env.obs_noise
            u = lambda scale, k: self._rng.uniform(-scale * level, scale * level, (n, k))  # noqa: E731
            frame[:, slots.ANG_VEL] += u(NOISE["ang_vel"], 3)
            g = frame[:, slots.GRAVITY] + u(NOISE["gravity"], 3)
            frame[:, slots.GRAVITY] = g / np.linalg.norm(g, axis=1, keepdims=True)
            frame[:, slots.JOINT_POS] += u(NOISE["joint"], 12)
            frame[:, slots.LAST_ACTION] += u(NOISE["last_action"], 12)
        self.frames = pupper.push_frame(self.frames, frame)

    def actor_input(self) -> np.ndarray:
        return pupper.network_input(self.frames, self.omega)

    def _privileged(self) -> np.ndarray:
        obs = self._obs
        v = kin.forward_velocity(obs["base_quat"], obs["base_lin_vel"])
        pitch = kin.pitch(obs["base_quat"])
        gait = self.gait_index()
        phase = 2 * np.pi * gait_phase(obs["time"], gait)
        return np.column_stack([
            v, kin.lateral_velocity(obs["base_quat"], obs["base_lin_vel"]), pitch,
            kin.roll(obs["base_quat"]), obs["base_pos"][:, 2], obs["contacts"],
            v - self.omega[:, 0], pitch - self.omega[:, 1], np.sin(phase), np.cos(phase),
            kin.wrap(kin.heading(obs["base_quat"]) - self.env.heading_ref),
        ]).astype(np.float32)

    def get_observations(self) -> TensorDict:
        actor = self.actor_input()
        critic = np.concatenate([actor, self._privileged()], axis=1)
        return TensorDict({"actor": torch.from_numpy(actor), "critic": torch.from_numpy(critic)},
                          batch_size=[self.num_envs])

    # teacher ----------------------------------------------------------------------------------
    def teacher_targets(self) -> np.ndarray:
        """The gait controller's joint targets for the current state and omega."""
        if self._teacher is None:
            from gaitpref.policies.controller import GaitController
            from gaitpref.train.config import teacher_config

            self._teacher = GaitController(teacher_config(self.config.dagger.teacher), control_dt=self.dt)
        return self._teacher.act(self._obs, self.omega)

    def gait_index(self) -> np.ndarray:
        return pupper.gait_index(self.omega)

    def targets_to_u(self, targets: np.ndarray) -> np.ndarray:
        """The robot-format action u whose mapped target is nearest `targets` (each robot's gait's action space)."""
        return action_space.to_u(targets, self.gait_index(), self.lower, self.upper, self.spaces)

    # step -------------------------------------------------------------------------------------
    def step_u(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """Apply raw actions u in (-1, 1) (N, 12); returns total reward, terminated, truncated
        and the env's info. The observation and histories advance."""
        targets = action_space.targets(u, self.gait_index(), self.lower, self.upper, self.spaces)
        e = self.config.env
        applied = targets
        if e.action_latency_p > 0:  # the robot's one-tick delay: last step's commanded targets
            late = self._rng.random(self.num_envs) < e.action_latency_p
            applied = np.where(late[:, None], self._prev_targets, targets)
            self._prev_targets = targets
        obs, _, terminated, truncated, info = self.env.step(applied)
        feats = info["features"]
        step = info["record"]  # this step before any reset
        gait = self.gait_index()
        # the contract's figures skip the first second (gaitpref.rollout.SETTLE_S): so does its measure here
        settled = step["time"] > SETTLE_S + 1e-9
        so_far, now = self.gait_match.update(step["contacts"], step["time"], settled)
        now = np.where(settled[:, None], now, 0.0)
        terms = dict(info["reward_terms"])
        terms["gait"] = self.gait_weight * np.sum(now * self.omega[:, 2:5], axis=1)
        commanded = so_far[np.arange(self.num_envs), gait]
        v, pitch = feats.forward_velocity[:, 0].numpy(), feats.pitch[:, 0].numpy()
        terms["fall"] = -e.fall_penalty * terminated
        if e.gait_bonus:  # the commanded gait's lead over the best other: standing still earns nothing
            others = np.where(np.eye(len(GAITS), dtype=bool)[gait], -np.inf, now).max(axis=1)
            terms["gait_bonus"] = e.gait_bonus * (now[np.arange(self.num_envs), gait] - others)
        for name, error in (("velocity", v - self.omega[:, 0]), ("pitch", pitch - self.omega[:, 1]),
                            ("heading", feats.heading_error[:, 0].numpy())):
            scale, sigma = getattr(e, f"{name}_bonus"), getattr(e, f"{name}_bonus_sigma")
            if scale:
                terms[f"{name}_bonus"] = scale * np.exp(-(error / sigma) ** 2)
        total = sum(terms.values())
        done = terminated | truncated
        self.stats.add(v, pitch, commanded, self.omega, settled, total, terminated, truncated, terms, done)

        self._obs = obs
        self.last_u = np.asarray(u, dtype=np.float64).copy()
        ids = np.flatnonzero(done)
        if len(ids):  # the env has reset them: new omegas, the robot's initial buffers
            self.omega[ids] = self.sample_omega(len(ids))
            self.command_goal[ids] = self.omega[ids, :2]
            self.env.set_omega(self.omega[ids], ids)
        self._resample_mid_episode()
        if len(ids):
            self._start_episodes(ids)
        self._push_frames()
        self.episode_length_buf = torch.from_numpy(self.env.steps.copy())
        return total * e.reward_scale, terminated, truncated, info

    def step(self, actions: torch.Tensor):
        """rsl-rl's step: actions are pre-tanh outputs z."""
        u = np.tanh(actions.detach().cpu().numpy().astype(np.float64))
        reward, terminated, truncated, _ = self.step_u(u)
        done = terminated | truncated
        extras = {"time_outs": torch.from_numpy(truncated.astype(np.float32))}
        return (self.get_observations(), torch.from_numpy(reward.astype(np.float32)),
                torch.from_numpy(done.astype(np.float32)), extras)

    def close(self) -> None:
        self.env.close()


class EpisodeStats:
    """Running figures between `pop()` calls: velocity and pitch errors and the commanded
    gait's contact agreement (settled steps only), falls per finished episode, and each reward
    term's mean per step (reward/<name>)."""

    def __init__(self):
        self.clear()

    def clear(self) -> None:
        self.n = 0
        self.vel_err = self.pitch_err = self.gait = self.reward = 0.0
        self.falls = self.episodes = 0
        self.terms: dict[str, float] = {}

    def add(self, v, pitch, gait_agreement, omega, settled, reward, terminated, truncated,
            terms: dict[str, np.ndarray], done: np.ndarray) -> None:
        """One step's forward velocity, pitch and commanded-gait agreement, (num_envs,) each;
        `settled`: the robots past their episode's first second."""
        settled = settled & ~done
        self.reward += float(np.sum(reward))
        for name, value in terms.items():
            self.terms[name] = self.terms.get(name, 0.0) + float(np.sum(value))
        self.falls += int(np.sum(terminated))
        self.episodes += int(np.sum(terminated | truncated))
        if not settled.any():
            return
        s = settled
        self.n += int(s.sum())
        self.vel_err += float(np.sum(np.abs(v - omega[:, 0])[s]))
        self.pitch_err += float(np.sum(np.abs(pitch - omega[:, 1])[s]))
        self.gait += float(np.sum(gait_agreement[s]))

    def pop(self, env_steps: int) -> dict[str, float]:
        n = max(self.n, 1)
        per_step = 1.0 / max(env_steps, 1)
        out = {"reward_per_step": self.reward * per_step, "vel_err": self.vel_err / n,
               "pitch_err": self.pitch_err / n, "gait_match": self.gait / n,
               "falls_per_episode": self.falls / max(self.episodes, 1), "episodes": float(self.episodes)}
        out.update({f"reward/{name}": value * per_step for name, value in self.terms.items()})
        self.clear()
        return out
