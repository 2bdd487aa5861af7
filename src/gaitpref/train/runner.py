"""PPO on the robot-format gait policy: rsl-rl-lib's PPO (algorithm, MLP models, rollout
storage) driven by the training loop DAgger runs too (gaitpref.train.loop, in the style of
rsl-rl's OnPolicyRunner: a tqdm progress bar with reward and tracking errors, log.jsonl and
TensorBoard scalars in one layout, each reward term as reward/<name>), periodic checkpoints in
our policy format, and resuming from them.

The actor is rsl-rl's MLPModel with the PupperNet's layout: its Gaussian is over the pre-tanh
output z and the environment applies u = tanh(z), so the policy the robot runs is
tanh(mean). A run usually starts from a DAgger checkpoint (`--resume` a run whose algorithm
was dagger): its weights and input normalisation become the actor's (the normalisation then
stays fixed), and the critic, new, is trained alone for `critic_warmup_iterations`.

Output directory:
    latest.pt          the newest checkpoint (policy + full PPO state), for --resume
    model_<iter>.pt    periodic checkpoints
    policy.pt          the final policy alone (no training state): small, shippable
    config.json        the resolved TrainConfig
    tb/                TensorBoard event files
"""

from __future__ import annotations

import contextlib
import copy
import io
import time
from pathlib import Path

import torch

from gaitpref.errors import ConfigError
from gaitpref.policies.action_space import ACTION_SPACES
from gaitpref.policies.pupper import (PupperNet, action_spaces_from_checkpoint, load_pupper_checkpoint,
                                      net_from_checkpoint, save_pupper_checkpoint, training_state)
from gaitpref.train.config import TrainConfig
from gaitpref.train.env import PupperTrainEnv
from gaitpref.train.loop import TrainingLoop


def rsl_config(cfg: TrainConfig) -> dict:
    """The train_cfg dict rsl-rl's PPO.construct_algorithm expects."""
    p, pol = cfg.ppo, cfg.policy
    model = lambda hidden: {"class_name": "MLPModel", "hidden_dims": list(hidden),  # noqa: E731
                            "activation": pol.activation, "obs_normalization": True}
    actor = model(pol.hidden)
    actor["distribution_cfg"] = {"class_name": "GaussianDistribution", "init_std": pol.init_std,
                                 "std_type": "scalar"}
    return {
        "algorithm": {"class_name": "PPO", "num_learning_epochs": p.num_learning_epochs,
                      "num_mini_batches": p.num_mini_batches, "clip_param": p.clip_param,
                      "gamma": p.gamma, "lam": p.lam, "value_loss_coef": p.value_loss_coef,
                      "entropy_coef": p.entropy_coef, "learning_rate": p.learning_rate,
                      "max_grad_norm": p.max_grad_norm, "schedule": p.schedule,
                      "desired_kl": p.desired_kl},
        "actor": actor,
        "critic": model(pol.critic_hidden),
        "obs_groups": {"actor": ["actor"], "critic": ["critic"]},
        "num_steps_per_env": p.num_steps_per_env,
        "multi_gpu": None,
    }


class Trainer(TrainingLoop):
    def __init__(self, config: TrainConfig, out_dir: Path, resume: Path | None = None,
                 progress: bool = True, command: str = ""):
        from rsl_rl.algorithms import PPO

        self.out_dir = Path(out_dir)
        self.progress = progress
        self.command = command
        self.iteration = 0
        self.steps = 0
        self.wall_s = 0.0
        self.ppo_iterations = 0  # PPO iterations of this stage (the critic warm-up counts them)
        payload = None
        if resume is not None:
            payload = load_pupper_checkpoint(resume)
            training_state(payload, resume)
        self.config = config.validate()
        torch.manual_seed(config.seed)
        torch.set_num_threads(max(1, config.torch_threads))
        # a resumed run keeps the action spaces its checkpoint was trained in
        self.spaces = action_spaces_from_checkpoint(payload) if payload is not None else ACTION_SPACES
        self.env = PupperTrainEnv(config, seed=config.seed + (payload["train"]["iteration"] if payload else 0),
                                  spaces=self.spaces)
        self.train_cfg = rsl_config(config)
        with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the models
            self.alg = PPO.construct_algorithm(self.env.get_observations(), self.env, self.train_cfg, "cpu")
        if payload is not None:
            self.command = " && ".join(c for c in (payload["meta"].get("train_command", ""), command) if c)
            self.iteration = int(payload["train"]["iteration"])
            self.steps = int(payload["train"]["steps"])
            self.wall_s = float(payload["train"]["wall_s"])
            if "alg" in payload["train"]:  # a PPO run: everything continues
                try:
                    self.alg.load(payload["train"]["alg"], None, strict=True)
                except (RuntimeError, ValueError, KeyError) as exc:
                    raise ConfigError(f"checkpoint {str(resume)!r} does not fit this config's networks: "
                                      f"{str(exc).splitlines()[0]}") from None
                self.ppo_iterations = int(payload["train"].get("ppo_iterations", 0))
            else:  # a DAgger run: its student becomes the actor
                self._init_actor(net_from_checkpoint(payload), resume)
        self._freeze_actor_normalisation()
        self._make_anchor(payload)

    def _make_anchor(self, payload: dict | None) -> None:
        """The frozen copy of the actor PPO started from (`[ppo] anchor_coef`): the actor as
        it stands when this stage begins from a DAgger student or from scratch, the saved
        anchor when a PPO run resumes (or, for a run saved without one, its actor now)."""
        self.anchor = None
        if self.config.ppo.anchor_coef <= 0:
            return
        self.anchor = copy.deepcopy(self.alg.actor.mlp)
        saved = (payload or {}).get("train", {}).get("anchor")
        if saved is not None:
            self.anchor.load_state_dict(saved)
        self.anchor.requires_grad_(False)
        self.anchor_optimizer = torch.optim.Adam(self.alg.actor.mlp.parameters(), lr=self.config.ppo.learning_rate)

    def anchor_coef(self) -> float:
        p = self.config.ppo
        if self.anchor is None:
            return 0.0
        return p.anchor_coef * max(0.0, 1.0 - self.ppo_iterations / p.anchor_decay_iterations)

    def _pull_to_anchor(self, inputs: torch.Tensor) -> float:
        """`anchor_batches` Adam steps on Huber(pre-tanh mean, the anchor's) over the
        iteration's actor inputs (split into that many batches), each at coef x PPO's learning
        rate; the mean loss."""
        coef = self.anchor_coef()
        norm, mlp = self.alg.actor.obs_normalizer, self.alg.actor.mlp
        with torch.no_grad():
            x = norm(inputs)
            target = self.anchor(x)
        for group in self.anchor_optimizer.param_groups:
            group["lr"] = coef * float(self.alg.learning_rate)
        total = 0.0
        for rows in torch.randperm(len(x)).chunk(self.config.ppo.anchor_batches):
            loss = torch.nn.functional.huber_loss(mlp(x[rows]), target[rows], delta=1.0)
            self.anchor_optimizer.zero_grad()
            loss.backward()
            self.anchor_optimizer.step()
            total += float(loss.detach())
        return total / self.config.ppo.anchor_batches

    def _init_actor(self, net: PupperNet, source) -> None:
        actor = self.alg.actor
        try:
            actor.mlp.load_state_dict(net.mlp.state_dict())
        except RuntimeError as exc:
            raise ConfigError(f"checkpoint {str(source)!r} does not fit [policy] hidden/activation: "
                              f"{str(exc).splitlines()[0]}") from None
        # the normaliser's buffers through torch's public state_dict (rsl-rl has no setter);
        # the count is large so that it stays frozen below: the student's statistics stay
        norm = actor.obs_normalizer
        state = norm.state_dict()
        state.update({"_mean": net.obs_mean[None], "_std": net.obs_std[None], "_var": net.obs_std[None] ** 2,
                      "count": torch.full_like(state["count"], 10**9)})
        norm.load_state_dict(state)

    def _freeze_actor_normalisation(self) -> None:
        # the actor's input normalisation is the student's (or, from scratch, learned during
        # the first iterations only): a moving normaliser would change the policy under PPO
        norm = self.alg.actor.obs_normalizer
        norm.until = int(norm.count) if int(norm.count) > 0 else self.config.steps_per_iteration * 4

    # policy extraction ------------------------------------------------------------------------
    def policy_net(self) -> PupperNet:
        actor, pol = self.alg.get_policy(), self.config.policy
        net = PupperNet(pol.history, tuple(pol.hidden), pol.activation, eps=float(actor.obs_normalizer.eps))
        net.mlp.load_state_dict(actor.mlp.state_dict())
        with torch.no_grad():
            net.obs_mean.copy_(actor.obs_normalizer.mean)
            net.obs_std.copy_(actor.obs_normalizer.std)
        return net.eval()

    def meta(self) -> dict:
        return {"algorithm": "ppo", "train_steps": self.steps, "train_wall_s": round(self.wall_s, 1),
                "train_command": self.command}

    def save(self, path: Path, with_state: bool = True) -> None:
        state = None
        if with_state:
            state = {"alg": self.alg.save(), "iteration": self.iteration, "steps": self.steps,
                     "wall_s": self.wall_s, "config": self.config.to_dict(),
                     "ppo_iterations": self.ppo_iterations}
            if self.anchor is not None:
                state["anchor"] = self.anchor.state_dict()
        save_pupper_checkpoint(path, self.policy_net(), self.meta(), state, self.spaces)

    # loop (gaitpref.train.loop) --------------------------------------------------------------
    def _actor_trainable(self, trainable: bool) -> None:
        for p in self.alg.actor.parameters():
            p.requires_grad_(trainable)

    def before_learning(self) -> None:
        self._obs = self.env.get_observations()
        self.alg.train_mode()

    def after_learning(self) -> None:
        self._actor_trainable(True)

    def iterate(self) -> tuple[dict[str, float], float, float]:
        cfg = self.config
        warmup = self.ppo_iterations < cfg.ppo.critic_warmup_iterations
        self._actor_trainable(not warmup)
        t0 = time.perf_counter()
        obs = self._obs
        pulled = self.anchor is not None and not warmup and self.anchor_coef() > 0
        inputs = []
        with torch.inference_mode():
            for _ in range(cfg.ppo.num_steps_per_env):
                if pulled:
                    inputs.append(obs["actor"].clone())
                actions = self.alg.act(obs)
                obs, rewards, dones, extras = self.env.step(actions)
                self.alg.process_env_step(obs, rewards, dones, extras)
            self.alg.compute_returns(obs)
        self._obs = obs
        t1 = time.perf_counter()
        losses = self.alg.update()
        if pulled:
            losses["anchor"] = self._pull_to_anchor(torch.cat(inputs))
        t2 = time.perf_counter()
        figures = {f"loss_{k}": float(v) for k, v in losses.items()}
        if self.anchor is not None:
            figures["anchor_coef"] = self.anchor_coef() if not warmup else 0.0
        self.ppo_iterations += 1
        figures.update(lr=float(self.alg.learning_rate), critic_warmup=float(warmup),
                       action_std=float(self.alg.get_policy().output_std.detach().mean()))
        return figures, t1 - t0, t2 - t1

    def close(self) -> None:
        self.env.close()


def saved_config(resume: Path) -> TrainConfig:
    """The TrainConfig a resumable checkpoint (or run directory) was trained with."""
    return TrainConfig.from_dict(training_state(load_pupper_checkpoint(resume), resume)["config"])


def make_trainer(config: TrainConfig, out_dir: Path, resume: Path | None = None, progress: bool = True,
                 command: str = ""):
    """The trainer of `config.algorithm`: DAgger (distil the gait controller) or PPO."""
    if config.algorithm == "dagger":
        from gaitpref.train.dagger import DaggerTrainer

        return DaggerTrainer(config, out_dir, resume=resume, progress=progress, command=command)
    return Trainer(config, out_dir, resume=resume, progress=progress, command=command)
