"""rsl-rl's VecEnv over PupperVecEnv: torch tensors in and out, omega sampling, the residual.

- omega is drawn per episode (velocity, pitch uniform in bounds or, for `grid_fraction` of
  draws, from the evaluation grid's values; the gait uniform among the three, one-hot) and
  again mid-episode (velocity and pitch, every `omega_resample_s` on average; the gait keeps
  for the episode so the phase clock stays continuous).
- actions are the network's raw outputs u; joint targets are the GaitController's plus
  `action_scale * clip(u)` for a residual policy, else the default pose plus that.
- reward: the env's r_omega minus `residual_penalty * |u|^2` minus `fall_penalty` at a fall,
  plus an optional sharper velocity term `velocity_bonus * exp(-((v - omega_v) / sigma)^2)`
  and `gait_bonus` x the commanded gait's contact agreement, times `reward_scale`.
- finished robots are reset at once, so the returned observation is the new episode's first
  one (rsl-rl's convention); `extras["time_outs"]` marks truncations for bootstrapping.
- domain randomisation: per-robot floor friction, mass, base CoM shift, servo kp and kd,
  action latency (redrawn at each reset) and random pushes (the env's options), observation noise here.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from tensordict import TensorDict

from gaitpref.policies.learned import observation_vector
from gaitpref.robot import model as robot
from gaitpref.sim import kinematics as kin
from gaitpref.sim.vec_env import EnvConfig, PupperVecEnv
from gaitpref.task.omega import PITCH_BOUNDS, VELOCITY_BOUNDS
from gaitpref.train.config import TrainConfig

try:  # rsl-rl's abstract base; the adapter works without it (duck typing) in case it is absent
    from rsl_rl.env import VecEnv as _RslVecEnv
except ImportError:  # pragma: no cover
    _RslVecEnv = object

GRID_VELOCITIES = np.array([-0.5, -0.25, 0.0, 0.25, 0.5])
GRID_PITCHES = np.array([-0.3, -0.15, 0.0, 0.15, 0.3])
PRIVILEGED_DIM = 11  # forward & lateral velocity, pitch, roll, height, contacts (4), errors (2)
SETTLE_STEPS = 50  # tracking statistics skip the first second of an episode


class PupperRslEnv(_RslVecEnv):
    def __init__(self, config: TrainConfig, seed: int | None = None):
        self.config = config
        e = config.env
        seed = config.seed if seed is None else seed
        env_cfg = EnvConfig(episode_seconds=e.episode_seconds, push_interval_s=e.push_interval_s,
                            push_speed=e.push_speed, randomisation=e.randomisation)
        self.env = PupperVecEnv(config.num_envs, env_cfg, seed=seed)
        self.num_envs = config.num_envs
        self.num_actions = robot.NUM_JOINTS
        self.max_episode_length = self.env.max_steps
        self.device = "cpu"
        self.cfg = dataclasses.asdict(e)
        self._rng = np.random.default_rng(seed + 1)
        self.controller = None
        if config.policy.residual:
            from gaitpref.policies.controller import GaitController

            self.controller = GaitController()
        self.omega = self.sample_omega(self.num_envs)
        self.env.set_omega(self.omega)
        self._obs, _ = self.env.reset(seed=seed)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self.stats = EpisodeStats()

    # omega ------------------------------------------------------------------------------------
    def sample_omega(self, n: int) -> np.ndarray:
        rng, frac = self._rng, self.config.env.grid_fraction
        on_grid = rng.random(n) < frac
        v = np.where(on_grid, rng.choice(GRID_VELOCITIES, n), rng.uniform(*VELOCITY_BOUNDS, n))
        p = np.where(rng.random(n) < frac, rng.choice(GRID_PITCHES, n), rng.uniform(*PITCH_BOUNDS, n))
        odds = np.asarray(self.config.env.gait_odds, dtype=np.float64)
        gait = np.eye(3)[rng.choice(3, n, p=odds / odds.sum())]
        return np.column_stack([v, p, gait])

    def _resample_mid_episode(self) -> None:
        interval = self.config.env.omega_resample_s
        if interval <= 0:
            return
        ids = np.flatnonzero(self._rng.random(self.num_envs) < robot.CONTROL_DT / interval)
        if len(ids):
            self.omega[ids, :2] = self.sample_omega(len(ids))[:, :2]
            self.env.set_omega(self.omega[ids], ids)

    # observations -----------------------------------------------------------------------------
    def _observations(self) -> TensorDict:
        obs = self._obs
        actor = observation_vector(obs, self.omega)
        v = kin.forward_velocity(obs["base_quat"], obs["base_lin_vel"])
        pitch = kin.pitch(obs["base_quat"])
        priv = np.column_stack([
            v, kin.lateral_velocity(obs["base_quat"], obs["base_lin_vel"]), pitch,
            kin.roll(obs["base_quat"]), obs["base_pos"][:, 2], obs["contacts"],
            v - self.omega[:, 0], pitch - self.omega[:, 1],
        ]).astype(np.float32)
        critic = np.concatenate([actor, priv], axis=1)
        if self.config.env.obs_noise > 0:
            actor = actor + self._rng.normal(0, self.config.env.obs_noise, actor.shape).astype(np.float32)
        return TensorDict({"actor": torch.from_numpy(actor), "critic": torch.from_numpy(critic)},
                          batch_size=[self.num_envs])

    def get_observations(self) -> TensorDict:
        return self._observations()

    # step -------------------------------------------------------------------------------------
    def joint_targets(self, u: np.ndarray) -> np.ndarray:
        p = self.config.policy
        residual = p.action_scale * np.clip(u, -p.action_clip, p.action_clip)
        if self.controller is not None:
            return self.controller.act(self._obs, self.omega) + residual
        return robot.DEFAULT_POSE + residual

    def step(self, actions: torch.Tensor):
        u = actions.detach().cpu().numpy().astype(np.float64)
        targets = self.joint_targets(u)
        obs, rew, terminated, truncated, info = self.env.step(targets)
        e = self.config.env
        clipped = np.clip(u, -self.config.policy.action_clip, self.config.policy.action_clip)
        feats = info["features"]
        v, pitch = feats.forward_velocity[:, 0].numpy(), feats.pitch[:, 0].numpy()
        terms = dict(info["reward_terms"])
        terms["residual"] = -e.residual_penalty * np.sum(clipped ** 2, axis=1)
        terms["fall"] = -e.fall_penalty * terminated
        if e.velocity_bonus:
            terms["velocity_bonus"] = e.velocity_bonus * np.exp(-((v - self.omega[:, 0]) / e.velocity_bonus_sigma) ** 2)
        commanded = feats.gait_agreement[:, 0].numpy()[np.arange(self.num_envs), np.argmax(self.omega[:, 2:5], axis=1)]
        if e.gait_bonus:
            terms["gait_bonus"] = e.gait_bonus * commanded
        total = sum(terms.values())
        done = terminated | truncated
        self.stats.add(v, pitch, commanded, self.omega, self.env.steps, total, terminated, truncated,
                       terms, done)

        ids = np.flatnonzero(done)
        if len(ids):  # the env has reset them: their new episodes get new omegas
            self.omega[ids] = self.sample_omega(len(ids))
            self.env.set_omega(self.omega[ids], ids)
        self._resample_mid_episode()
        self._obs = obs
        self.episode_length_buf = torch.from_numpy(self.env.steps.copy())
        extras = {"time_outs": torch.from_numpy(truncated.astype(np.float32))}
        return (self._observations(), torch.from_numpy((total * e.reward_scale).astype(np.float32)),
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

    def add(self, v, pitch, gait_agreement, omega, steps, reward, terminated, truncated,
            terms: dict[str, np.ndarray], done: np.ndarray) -> None:
        """One step's forward velocity, pitch and commanded-gait agreement, (num_envs,) each.
        `steps` counts each robot's steps in its episode; 0 where the step ended it (reset)."""
        settled = (steps >= SETTLE_STEPS) & ~done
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
