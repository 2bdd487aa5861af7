"""Synthetic users for tests and studies: a hidden omega*, candidates near it, an oracle.

`draw_target` picks omega* (a random gait, velocity and pitch uniform in its envelope);
`draw_candidates` perturbs it the way a language model's proposals scatter around an intent
(velocity sd 0.2, pitch sd 0.12, the right gait 60 % of the time, clipped to the bounds).
`evaluate` rolls out every candidate of every draw in one batch, ranks them with an oracle,
fits omega and compares it to omega* and to simply deploying the top-ranked candidate.

    python -m gaitpref.preference.synthetic --draws 20 --n 8 --mistakes 0,0.1,0.2,0.3
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from gaitpref.task.envelope import clip_into, scale_into
from gaitpref.task.omega import GAITS, LOWER, UPPER, Omega

VELOCITY_SD = 0.2
PITCH_SD = 0.12
RIGHT_GAIT = 0.6


def draw_target(rng: np.random.Generator) -> Omega:
    v = float(rng.uniform(LOWER[0], UPPER[0]))
    p = float(rng.uniform(LOWER[1], UPPER[1]))
    gait = GAITS[int(rng.integers(len(GAITS)))]
    return Omega.make(*scale_into(v, p, gait), gait)  # uniform over what that gait can do


def draw_candidates(target: Omega, n: int, rng: np.random.Generator) -> list[Omega]:
    out = []
    for _ in range(n):
        v = float(np.clip(target.velocity + rng.normal(0, VELOCITY_SD), LOWER[0], UPPER[0]))
        p = float(np.clip(target.pitch + rng.normal(0, PITCH_SD), LOWER[1], UPPER[1]))
        if rng.random() < RIGHT_GAIT:
            gait = target.gait
        else:
            others = [g for g in GAITS if g != target.gait]
            gait = others[int(rng.integers(len(others)))]
        out.append(Omega.make(*clip_into(v, p, gait), gait))
    return out


@dataclass
class Draw:
    target: Omega
    candidates: list[Omega]
    records: list[dict]


def make_draws(n_draws: int, n: int, seconds: float, seed: int = 0) -> list[Draw]:
    """Draw targets and candidates, and roll out all candidates of all draws in one batch."""
    from gaitpref.rollout import RolloutSpec, rollout_batch

    rng = np.random.default_rng(seed)
    targets, cands = [], []
    for _ in range(n_draws):
        target = draw_target(rng)
        targets.append(target)
        cands.append(draw_candidates(target, n, rng))
    flat = [c for cs in cands for c in cs]
    records = rollout_batch(flat, RolloutSpec(seconds=seconds, seed=seed))
    return [Draw(t, cs, records[d * n:(d + 1) * n]) for d, (t, cs) in enumerate(zip(targets, cands))]


@dataclass
class DrawResult:
    target: Omega
    learned: Omega  # deployed
    top: Omega  # deployed top-ranked candidate
    ranking: str
    accuracy: float | None
    seconds: float
    candidate_mean: tuple[float, float] = (0.0, 0.0)  # the prior's centre: mean velocity, pitch


def evaluate(draws: Sequence[Draw], mistake_rate: float = 0.0, rationality: float | None = None,
             config=None, seed: int = 0) -> list[DrawResult]:
    from gaitpref.preference.learner import LearnConfig, features_from_records, fit
    from gaitpref.preference.oracle import OracleUser

    config = config or LearnConfig()
    out = []
    for d, draw in enumerate(draws):
        features, candidates, _ = features_from_records(draw.records)
        oracle = OracleUser(draw.target, rationality=rationality, mistake_rate=mistake_rate)
        ranking = oracle.rank(features, seed=seed * 100_003 + d)
        result = fit(features, ranking, candidates, replace(config, seed=seed))
        top = draw.candidates[ranking.order[0]].deployed()
        out.append(DrawResult(draw.target, result.deployed, top, str(ranking), result.accuracy,
                              result.seconds, tuple(float(v) for v in candidates[:, :2].mean(0))))
    return out


def metrics(results: Sequence[DrawResult]) -> dict:
    def errs(attr):
        est = np.array([getattr(r, attr).to_array() for r in results])
        tgt = np.array([r.target.to_array() for r in results])
        gait = np.mean([getattr(r, attr).gait == r.target.gait for r in results])
        return {
            "gait_accuracy": float(gait),
            "velocity_error": float(np.mean(np.abs(est[:, 0] - tgt[:, 0]))),
            "pitch_error": float(np.mean(np.abs(est[:, 1] - tgt[:, 1]))),
            "deployed_mse": float(np.mean((est - tgt) ** 2)),
        }

    mean = np.array([r.candidate_mean for r in results])
    tgt = np.array([r.target.to_array()[:2] for r in results])
    return {"learned": errs("learned"), "top": errs("top"),
            # no ranking at all: the candidates' mean velocity and pitch (the prior's centre)
            "candidate_mean": {"velocity_error": float(np.mean(np.abs(mean[:, 0] - tgt[:, 0]))),
                               "pitch_error": float(np.mean(np.abs(mean[:, 1] - tgt[:, 1])))},
            "fit_seconds_median": float(np.median([r.seconds for r in results]))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gaitpref.preference.synthetic",
                                     description="oracle study: learned omega vs top-1 candidate")
    parser.add_argument("--draws", type=int, default=20)
    parser.add_argument("--n", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mistakes", default="0,0.1,0.2,0.3",
                        help="comma-separated mistake rates")
    parser.add_argument("--rationality", type=float, default=None)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    draws = make_draws(args.draws, args.n, args.seconds, args.seed)
    rows = []
    for rate in [float(x) for x in args.mistakes.split(",")]:
        m = metrics(evaluate(draws, rate, args.rationality, seed=args.seed))
        rows.append({"mistake_rate": rate, **m})
        if not args.json:
            le, to = m["learned"], m["top"]
            print(f"mistakes={rate:.2f} learned: gait {le['gait_accuracy']:.2f} |v| "
                  f"{le['velocity_error']:.3f} |pitch| {le['pitch_error']:.3f} mse "
                  f"{le['deployed_mse']:.3f}   top-1: gait {to['gait_accuracy']:.2f} |v| "
                  f"{to['velocity_error']:.3f} |pitch| {to['pitch_error']:.3f} mse "
                  f"{to['deployed_mse']:.3f}   candidates' mean: |v| "
                  f"{m['candidate_mean']['velocity_error']:.3f} |pitch| "
                  f"{m['candidate_mean']['pitch_error']:.3f}")
    if args.json:
        print(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
