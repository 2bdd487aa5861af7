"""Evaluation of any policy on each gait's envelope grid (gaitpref.task.envelope: velocity in
five steps by pitch in three across the gait's reachable envelope, 45 omegas for the three
gaits; trot and pace over {-0.5, -0.25, 0, 0.25, 0.5} x {-0.3, 0, 0.3}) plus random omegas
inside the envelopes, under
nominal conditions and with pushes and per-robot floor friction, scored like the foundation
contract (10 s rollouts, figures after the first second, `gaitpref.rollout.summarize`).

Any policy runs through a `runner(omegas, seconds, seed, env_config) -> records`: by default
`rollout_batch` on a Policy (the training's env), or the robot harness on exported policy
JSONs (`gaitpref.deploy.harness.json_runner`), whose records have the same keys. Each result
keeps the |heading drift| in rad/s (`yaw`: summarize()'s yaw_rate of a robot told to go
straight)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
from gaitpref.sim.vec_env import EnvConfig, Randomisation
from gaitpref.task.envelope import ENVELOPES, ROLLOUT_SECONDS, grid_omegas
from gaitpref.task.omega import GAITS, Omega

CONDITIONS: dict[str, EnvConfig] = {
    "nominal": EnvConfig(episode_seconds=1e9),
    "pushes": EnvConfig(episode_seconds=1e9, push_interval_s=2.0, push_speed=0.3,
                        randomisation=Randomisation(friction_range=(0.6, 1.4))),
    # not in the default run: the shipped policy's training randomisation, without pushes
    "randomised": EnvConfig(episode_seconds=1e9, randomisation=Randomisation(
        friction_range=(0.6, 1.4), mass_range=(0.9, 1.2), com_shift=0.02, kp_range=(0.8, 1.1), kd_range=(0.8, 1.4))),
}


def random_omegas(n: int, seed: int, gaits=GAITS) -> list[Omega]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        gait = gaits[int(rng.integers(len(gaits)))]
        reach = ENVELOPES[gait]
        out.append(Omega.make(float(rng.uniform(-reach.max_speed, reach.max_speed)),
                              float(rng.uniform(-reach.max_pitch, reach.max_pitch)), gait))
    return out


@dataclass(frozen=True)
class Result:
    condition: str
    set: str  # "grid" or "random"
    omega: Omega
    vel_err: float
    pitch_err: float
    gait_match: float
    fell: bool
    yaw: float = 0.0  # |mean heading drift| rad/s
    margin: float = 0.0  # commanded gait's agreement minus the best other gait's
    seed: int = 0


Runner = Callable[[Sequence[Omega], float, int, EnvConfig], list]


def rollout_runner(policy_factory) -> Runner:
    """`policy_factory()` returns a fresh Policy (policies keep per-robot state)."""
    def run(omegas, seconds, seed, env):
        return rollout_batch(omegas, RolloutSpec(seconds=seconds, seed=seed, env=env), policy=policy_factory())
    return run


def evaluate(policy_factory=None, conditions=("nominal", "pushes"), n_random: int = 15, seconds: float = ROLLOUT_SECONDS,
             seed: int = 0, gaits=GAITS, *, seeds: Sequence[int] | None = None,
             runner: Runner | None = None) -> list[Result]:
    """The grid and `n_random` random omegas (drawn from seed + 1000) under each condition, for
    `seed` or each of `seeds`; a Policy factory or a `runner` runs them."""
    runner = runner or rollout_runner(policy_factory)
    results = []
    for s_ in (seeds if seeds is not None else (seed,)):
        grid, rand = grid_omegas(gaits), random_omegas(n_random, s_ + 1000, gaits)
        omegas = grid + rand
        labels = ["grid"] * len(grid) + ["random"] * len(rand)
        for cond in conditions:
            records = runner(omegas, seconds, s_, CONDITIONS[cond])
            for omega, label, rec in zip(omegas, labels, records):
                s = summarize(rec, omega)
                results.append(Result(cond, label, omega, abs(s["mean_velocity"] - omega.velocity),
                                      abs(s["mean_pitch"] - omega.pitch), s["gait_match"][omega.gait], s["fell"],
                                      abs(s["yaw_rate"]), s["gait_margin"], s_))
    return results


def aggregate(results: list[Result]) -> dict[str, float]:
    if not results:
        return {"n": 0, "vel_err": float("nan"), "pitch_err": float("nan"), "gait_match": float("nan"),
                "yaw": float("nan"), "margin": float("nan"), "fall_rate": float("nan")}
    return {"n": len(results),
            "vel_err": float(np.mean([r.vel_err for r in results])),
            "pitch_err": float(np.mean([r.pitch_err for r in results])),
            "gait_match": float(np.mean([r.gait_match for r in results])),
            "yaw": float(np.mean([r.yaw for r in results])),
            "margin": float(np.mean([r.margin for r in results])),
            "fall_rate": float(np.mean([r.fell for r in results]))}


def table(results: list[Result], title: str = "") -> str:
    lines = []
    if title:
        lines.append(title)
    conditions = list(dict.fromkeys(r.condition for r in results))
    w = max([9, *map(len, conditions)])
    lines.append(f"{'condition':<{w}} {'set':<6} {'gait':<5} {'n':>3} {'vel_err':>8} {'pitch_err':>9} "
                 f"{'gait_match':>10} {'margin':>7} {'yaw':>7} {'fall_rate':>9}")
    for cond in conditions:
        for subset in ("grid", "random", "all"):
            for gait in (*GAITS, "all"):
                rows = [r for r in results if r.condition == cond and (subset == "all" or r.set == subset)
                        and (gait == "all" or r.omega.gait == gait)]
                if not rows or (subset == "random" and gait != "all"):
                    continue
                a = aggregate(rows)
                lines.append(f"{cond:<{w}} {subset:<6} {gait:<5} {a['n']:>3d} {a['vel_err']:>8.3f} "
                             f"{a['pitch_err']:>9.3f} {a['gait_match']:>10.3f} {a['margin']:>7.3f} {a['yaw']:>7.4f} {a['fall_rate']:>9.3f}")
    return "\n".join(lines)


def falls(results: list[Result]) -> list[str]:
    return [f"{r.condition} {r.set} {r.omega} seed {r.seed}" for r in results if r.fell]


def final_line(results: list[Result]) -> str:
    a = aggregate(results)
    return (f"vel_err={a['vel_err']:.4f} pitch_err={a['pitch_err']:.4f} gait_match={a['gait_match']:.4f} "
            f"yaw={a['yaw']:.4f} fall_rate={a['fall_rate']:.4f}")


def harness_figures(net, spaces, seconds: float = ROLLOUT_SECONDS, seed: int = 0,
                    conditions: Sequence[str] = ("nominal",)) -> dict[str, dict[str, float]]:
    """The contract's figures per gait for a PupperNet as the robot would run it: exported to
    each gait's policy JSON (its action space), loaded by the robot loader's rules and run in
    the robot harness on the gait's envelope grid. Per gait the means, the worst cell's
    velocity and pitch errors, agreement and margin, the largest |yaw| and the falls."""
    from gaitpref.deploy.harness import json_runner
    from gaitpref.deploy.policy_json import load_policy
    from gaitpref.train.export import policy_json

    policies = {g: load_policy(policy_json(net, g, spaces[g])) for g in GAITS}
    results = evaluate(conditions=tuple(conditions), n_random=0, seconds=seconds, seeds=(seed,),
                       runner=json_runner(policies))
    out = {}
    for gait in GAITS:
        rows = [r for r in results if r.omega.gait == gait]
        a = aggregate(rows)
        out[gait] = {"vel_err": a["vel_err"], "pitch_err": a["pitch_err"], "gait_match": a["gait_match"],
                     "margin": a["margin"], "yaw": a["yaw"], "falls": int(sum(r.fell for r in rows)),
                     "worst_vel_err": max(r.vel_err for r in rows), "worst_pitch_err": max(r.pitch_err for r in rows),
                     "worst_gait_match": min(r.gait_match for r in rows), "worst_margin": min(r.margin for r in rows),
                     "worst_yaw": max(r.yaw for r in rows), "cells": len(rows)}
    return out
