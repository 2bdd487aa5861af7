"""The golden set: bit-exact fingerprints of what the simulation, the gait controller, the
training envs and trainers, the robot harness, the export and the reward compute, so that a
refactor that must not change behaviour can prove it did not.

Each entry is a SHA-256 over the exact bytes (dtype, shape and data) of one group of arrays;
`golden.json` beside this file holds the committed fingerprints. The fast entries (a few
seconds) run in the suite (test_golden.py); the whole set, about a minute on two cores, with

    PYTHONPATH=src python tests/golden/golden_set.py check        # or: write (after a wanted change)
    PYTHONPATH=src python tests/golden/golden_set.py check --dump /tmp/golden.npz   # arrays too

Covered: the gait controller through the action mapping (two omegas per gait, nominal,
pushes with friction, full randomisation with latency, the 52 Hz tick with the board's
clamp), the learned policy (training/dagger3) in the env, the training env's observations,
rewards and terms for DAgger and PPO configs (noise, IMU and action latency, randomisation,
pushes and same-step resets on), a DAgger and a PPO trainer's first iterations (weights and
log figures), resuming training/dagger3 (DAgger, then PPO from it, then PPO from PPO), the
export of training/dagger3 to the robot's JSONs, the robot harness on them (latency,
pushes, randomisation) and on the robot's published policy, the reward's values and
gradients in omega, one fit of the learner and one task's cells of the simulation study.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Callable

# numpy picks its SIMD kernels from the CPU when it is imported, and its AVX-512 kernels round
# exp, sin and the like in other last bits than its AVX2 ones (every entry moved on an AVX-512
# machine, all 17 identical again with these off): the fingerprints are of the AVX2 (x86-64-v3)
# kernels, which every x86-64 machine of the last decade has. tests/conftest.py sets the same.
NUMPY_KERNELS = ("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR")
os.environ.setdefault(*NUMPY_KERNELS)

import numpy as np  # noqa: E402
import torch  # noqa: E402

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden.json"
REPO = HERE.parent.parent
DAGGER3 = REPO / "training" / "dagger3" / "latest.pt"
PUBLISHED = REPO / "tests" / "deploy" / "data" / "policy_latest.json.gz"
TIMING_KEYS = {"time", "wall_s", "steps_per_s", "collect_s", "fit_s", "learn_s", "update_s"}


def fingerprint(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for key in sorted(arrays):
        a = np.ascontiguousarray(np.asarray(arrays[key]))
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _flat(prefix: str, value, out: dict) -> None:
    """Nested dicts / lists of arrays, tensors and numbers into out[prefix/key] arrays."""
    if isinstance(value, dict):
        for k, v in value.items():
            _flat(f"{prefix}/{k}", v, out)
    elif isinstance(value, (list, tuple)) and value and not isinstance(value[0], (int, float, bool)):
        for i, v in enumerate(value):
            _flat(f"{prefix}/{i}", v, out)
    elif isinstance(value, torch.Tensor):
        out[prefix] = value.detach().cpu().numpy()
    elif value is None:
        out[prefix] = np.array([])
    elif isinstance(value, str):
        out[prefix] = np.frombuffer(value.encode(), dtype=np.uint8)
    else:
        out[prefix] = np.asarray(value)


def flat(value) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    _flat("", value, out)
    return out


# the gait controller and the learned policy in the env ---------------------------------------
def _omegas():
    from gaitpref.task.omega import Omega

    return [Omega.make(0.3, 0.0, "trot"), Omega.make(-0.25, 0.15, "trot"),
            Omega.make(0.25, -0.1, "pace"), Omega.make(-0.4, 0.25, "pace"),
            Omega.make(0.25, 0.0, "bound"), Omega.make(-0.2, -0.15, "bound")]


def _conditions():
    import dataclasses

    from gaitpref.robot import model as robot
    from gaitpref.sim.vec_env import EnvConfig, Randomisation
    from gaitpref.train.evaluate import CONDITIONS

    full = Randomisation(friction_range=(0.6, 1.4), mass_range=(0.9, 1.2), com_shift=0.02,
                         kp_range=(0.9, 1.1), kd_range=(0.8, 1.4), max_latency_s=0.004)
    return {
        "nominal": CONDITIONS["nominal"],
        "pushes": dataclasses.replace(CONDITIONS["pushes"], push_interval_s=1.0),
        "randomised_latency": EnvConfig(episode_seconds=1e9, randomisation=full, push_interval_s=1.0),
        "tick52_board": EnvConfig(episode_seconds=1e9, control_dt=robot.ROBOT_POLICY_DT, substeps=5,
                                  board_limits=True, randomisation=full),
    }


def controller_rollouts(condition: str, seconds: float = 3.0) -> dict:
    from gaitpref.policies.controller import GaitController
    from gaitpref.rollout import RolloutSpec, rollout_batch, summarize

    env = _conditions()[condition]
    policy = GaitController(control_dt=env.control_dt)
    records = rollout_batch(_omegas(), RolloutSpec(seconds=seconds, seed=7, env=env), policy=policy)
    return {"records": records, "summaries": json.dumps([summarize(r) for r in records], sort_keys=True)}


def learned_rollouts() -> dict:
    from gaitpref.policies.pupper import PupperPolicy
    from gaitpref.rollout import RolloutSpec, rollout_batch

    env = _conditions()["tick52_board"]
    return {"records": rollout_batch(_omegas(), RolloutSpec(seconds=2.0, seed=3, env=env),
                                     policy=PupperPolicy.load(DAGGER3))}


# the training env ---------------------------------------------------------------------------
def _train_config(algorithm: str, teacher: str = "", **env_changes):
    from gaitpref.train.config import DaggerSettings, EnvSettings, PolicySettings, PPOSettings, TrainConfig

    env = EnvSettings(episode_seconds=0.8, push_interval_s=0.4, omega_resample_s=0.3,
                      velocity_bonus=2.0, gait_bonus=3.0, imu_latency_p=0.5, obs_noise=1.0, **env_changes)
    return TrainConfig(algorithm=algorithm, num_envs=6, total_steps=6 * 8 * 2, seed=5, save_interval=1,
                       env=env, policy=PolicySettings(history=3, hidden=(16, 16), critic_hidden=(16, 16)),
                       dagger=DaggerSettings(steps_per_iteration=8, buffer_size=200, batch_size=16,
                                             normalise_after_iterations=1, beta_start=0.5, beta_end=0.5,
                                             teacher=teacher),
                       ppo=PPOSettings(num_steps_per_env=8, num_learning_epochs=1, num_mini_batches=2))


def train_env(algorithm: str, steps: int = 60, teacher: str = "", **env_changes) -> dict:
    from gaitpref.train.env import PupperTrainEnv

    env = PupperTrainEnv(_train_config(algorithm, teacher, **env_changes))
    rng = np.random.default_rng(11)
    out = {"start": dict(env.get_observations().items())}
    try:
        for k in range(steps):
            if algorithm == "dagger":
                label = env.targets_to_u(env.teacher_targets())
                u = np.where(rng.random((env.num_envs, 1)) < 0.5, label, rng.uniform(-1, 1, label.shape))
                reward, terminated, truncated, info = env.step_u(u)
                out[f"step{k}"] = {"label": label, "reward": reward, "terminated": terminated,
                                   "truncated": truncated, "terms": info["reward_terms"],
                                   "actor": env.actor_input(), "omega": env.omega.copy()}
            else:
                z = torch.from_numpy(rng.normal(0, 1, (env.num_envs, 12)).astype(np.float32))
                obs, reward, dones, extras = env.step(z)
                out[f"step{k}"] = {"obs": dict(obs.items()), "reward": reward, "dones": dones,
                                   "extras": extras, "omega": env.omega.copy()}
        out["stats"] = env.stats.pop(steps * env.num_envs)
    finally:
        env.close()
    return out


# trainers and checkpoints -------------------------------------------------------------------
def _log_figures(run: Path) -> list[dict]:
    lines = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines() if line.strip()]
    return [{k: v for k, v in line.items() if k not in TIMING_KEYS} for line in lines]


def _train(config, run: Path, resume: Path | None = None) -> dict:
    from gaitpref.policies.pupper import load_pupper_checkpoint
    from gaitpref.train.runner import make_trainer

    trainer = make_trainer(config, run, resume=resume, progress=False)
    try:
        trainer.learn()
    finally:
        trainer.close()
    payload = load_pupper_checkpoint(run / "latest.pt")
    train = {k: v for k, v in payload["train"].items() if k != "wall_s"}
    return {"log": json.dumps(_log_figures(run), sort_keys=True), "state": payload["state_dict"],
            "train": train, "spaces": json.dumps(payload["action_spaces"], sort_keys=True)}


def trainers() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        dagger = _train(_train_config("dagger"), tmp / "dagger")
        ppo = _train(_train_config("ppo"), tmp / "ppo")
        ppo_resumed = _train(_train_config("ppo").replace(total_steps=6 * 8 * 3), tmp / "ppo",
                             resume=tmp / "ppo" / "latest.pt")
    return {"dagger": dagger, "ppo": ppo, "ppo_resumed": ppo_resumed}


def _dagger3_config(algorithm: str):
    """A tiny run under dagger3's network: the override `gaitpref train --resume --config` takes."""
    import dataclasses

    from gaitpref.train.config import PolicySettings

    return _train_config(algorithm).replace(policy=dataclasses.replace(PolicySettings(), history=15))


def resume_dagger3() -> dict:
    from gaitpref.policies.pupper import load_pupper_checkpoint

    steps_done = int(load_pupper_checkpoint(DAGGER3)["train"]["steps"])
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        shutil.copytree(DAGGER3.parent, tmp / "dagger3")
        out = {}
        for algorithm in ("dagger", "ppo"):
            cfg = _dagger3_config(algorithm)
            cfg = cfg.replace(total_steps=steps_done + cfg.steps_per_iteration)
            out[algorithm] = _train(cfg, tmp / f"resumed_{algorithm}", resume=tmp / "dagger3" / "latest.pt")
    return out


def export_dagger3() -> dict:
    from gaitpref.train.export import export_pupper

    with tempfile.TemporaryDirectory() as tmp:
        result = export_pupper(DAGGER3, tmp)
        texts = {p.name: p.read_text().replace(str(DAGGER3), "<checkpoint>") for p in sorted(Path(tmp).iterdir())}
    return {"files": texts, "max_diff": result.max_diff}


# the robot harness --------------------------------------------------------------------------
def harness(which: str) -> dict:
    from gaitpref.deploy.harness import Latency, json_runner, load_policies
    from gaitpref.task.omega import GAITS
    from gaitpref.train.evaluate import CONDITIONS

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        if which == "dagger3":
            from gaitpref.train.export import export_pupper

            export_pupper(DAGGER3, tmp)
            policies = load_policies(Path(tmp), GAITS)
        else:
            import gzip

            path = Path(tmp) / "policy.json"
            path.write_bytes(gzip.decompress(PUBLISHED.read_bytes()))
            policies = load_policies(path, GAITS)
        runners = {"latency": json_runner(policies), "none": json_runner(policies, Latency(0.0, 0.0), False)}
        for condition in ("nominal", "pushes", "randomised"):
            for latency, runner in runners.items():
                if which != "dagger3" and latency == "none":
                    continue
                env = CONDITIONS[condition]
                if condition == "pushes":
                    import dataclasses

                    env = dataclasses.replace(env, push_interval_s=0.6)
                out[f"{condition}/{latency}"] = runner(_omegas(), 1.5, 4, env)
    return out


# the reward ---------------------------------------------------------------------------------
def reward_values_and_gradients() -> dict:
    from gaitpref.rollout import RolloutSpec, rollout_batch
    from gaitpref.task.reward import RewardFeatures, reward_terms, trajectory_return

    records = rollout_batch(_omegas()[::2], RolloutSpec(seconds=2.0, seed=1))
    feats = RewardFeatures.stack([RewardFeatures.from_record(r) for r in records])
    omega = torch.tensor([[0.2, -0.1, 0.3, 0.5, 0.2], [0.0, 0.2, 1.0, 0.0, 0.0], [-0.3, 0.0, 0.0, 0.1, 0.9]],
                         dtype=torch.float64, requires_grad=True)
    terms = reward_terms(feats, omega)
    ret = trajectory_return(feats, omega)
    (grad,) = torch.autograd.grad(ret.sum(), omega)
    return {"features": vars(feats), "terms": terms, "return": ret, "grad": grad}


# a fit and a small study ---------------------------------------------------------------------
def one_fit() -> dict:
    """The learner on an oracle's ranking of four controller rollouts."""
    from gaitpref.preference.learner import learn
    from gaitpref.preference.oracle import OracleUser
    from gaitpref.rollout import RolloutSpec, rollout_batch
    from gaitpref.task.omega import Omega

    records = rollout_batch(_omegas()[:4], RolloutSpec(seconds=3.0, seed=2))
    result = learn(records, OracleUser(Omega.make(0.1, 0.05, "trot")).rank(records))
    return {"omega": result.omega.to_array(), "deployed": result.deployed.to_array(),
            "gait_probabilities": result.gait_probabilities, "loss": result.loss,
            "data_loss": result.data_loss, "accuracy": result.accuracy, "agreement": result.agreement,
            "uncertainty": result.uncertainty, "iterations": result.iterations,
            "fits": [[g.velocity, g.pitch, g.velocity_sd, g.pitch_sd, g.energy, g.log_evidence]
                     for g in result.gait_fits]}


def small_study() -> dict:
    """One task's cells of the simulation study (lgpl, lgpl-refine, top-1; n = 4, one seed,
    3 s rollouts, offline prior): every figure of its rows."""
    from gaitpref.study.runner import StudyConfig, run_cells
    from gaitpref.study.tasks import load_tasks

    task = load_tasks()[0]
    config = StudyConfig(methods=("lgpl", "lgpl-refine", "top1"), n_values=(4,), seeds=1, seconds=3.0)
    rows, _ = run_cells(task, 4, 0, config.methods, config)
    return {f"{row['method']}": {k: v for k, v in row.items() if k not in ("task", "method")} for row in rows}


ENTRIES: dict[str, tuple[bool, Callable[[], dict]]] = {
    # name: (fast, compute)
    "controller/nominal": (True, lambda: controller_rollouts("nominal")),
    "controller/pushes": (True, lambda: controller_rollouts("pushes")),
    "controller/randomised_latency": (True, lambda: controller_rollouts("randomised_latency")),
    "controller/tick52_board": (True, lambda: controller_rollouts("tick52_board")),
    "learned/dagger3": (False, learned_rollouts),
    "train_env/dagger": (True, lambda: train_env("dagger")),
    "train_env/ppo": (True, lambda: train_env("ppo")),
    # the DAgger teacher tuned for the robot's latency, under that latency
    "train_env/dagger_robot_latency": (False, lambda: train_env("dagger", teacher="robot_latency",
                                                                action_latency_p=0.8, latency_draw="step")),
    # the robot's one-tick action delay and per-step IMU-latency draws
    "train_env/ppo_robot_latency": (True, lambda: train_env("ppo", action_latency_p=0.8, latency_draw="step")),
    "trainers": (False, trainers),
    "resume/dagger3": (False, resume_dagger3),
    "export/dagger3": (False, export_dagger3),
    "harness/dagger3": (False, lambda: harness("dagger3")),
    "harness/published": (True, lambda: harness("published")),
    "reward": (True, reward_values_and_gradients),
    "learner/fit": (True, one_fit),
    "study/small": (False, small_study),
}


@contextlib.contextmanager
def _deterministic():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            yield
    finally:
        torch.set_num_threads(threads)


def compute(names) -> dict[str, dict[str, np.ndarray]]:
    import io

    out = {}
    with _deterministic():
        for name in names:
            torch.manual_seed(0)
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                out[name] = flat(ENTRIES[name][1]())
    return out


class KernelsNotPinned(RuntimeError):
    """numpy was imported with its AVX-512 kernels on: no fingerprint can match."""


def require_pinned_kernels() -> None:
    from numpy._core._multiarray_umath import __cpu_features__

    if __cpu_features__.get("X86_V4"):
        raise KernelsNotPinned(f"numpy runs its AVX-512 kernels here; set {NUMPY_KERNELS[0]}=\"{NUMPY_KERNELS[1]}\" "
                               "before numpy is imported (tests/conftest.py does) to compare fingerprints")


def check(names) -> list[str]:
    """Names whose fingerprint differs from golden.json's (or that it lacks)."""
    require_pinned_kernels()
    want = json.loads(GOLDEN.read_text())
    got = compute(names)
    return [n for n in names if want.get(n) != fingerprint(got[n])]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("action", choices=("check", "write"))
    parser.add_argument("--fast", action="store_true", help="the suite's entries only")
    parser.add_argument("--only", nargs="*", help="these entries")
    parser.add_argument("--dump", type=Path, help="also save the arrays (npz) for diffing")
    args = parser.parse_args(argv)
    require_pinned_kernels()
    names = args.only or [n for n, (fast, _) in ENTRIES.items() if fast or not args.fast]
    import time

    t0 = time.perf_counter()
    got = compute(names)
    prints = {n: fingerprint(got[n]) for n in names}
    if args.dump:
        np.savez(args.dump, **{f"{n}{k}": v for n, arrays in got.items() for k, v in arrays.items()})
    if args.action == "write":
        old = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
        old.update(prints)
        GOLDEN.write_text(json.dumps(dict(sorted(old.items())), indent=1) + "\n")
        print(f"wrote {len(prints)} fingerprints to {GOLDEN} ({time.perf_counter() - t0:.1f} s)")
        return 0
    want = json.loads(GOLDEN.read_text())
    bad = [n for n in names if want.get(n) != prints[n]]
    for n in names:
        print(f"{'SAME' if n not in bad else 'DIFFERENT'} {n}")
    print(f"{len(names) - len(bad)}/{len(names)} identical ({time.perf_counter() - t0:.1f} s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
