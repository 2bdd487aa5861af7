"""`gaitpref learn`: learn omega from a ranking of rollouts (LGPL preference learning).

    gaitpref learn --rollouts out/a out/b out/c out/d --ranking 2,0=1,3 [--k 50] [--json]
                   [--rollout-out DIR] [--seed S]

The gait is learned as what the policy runs, one gait: the output says how sure the fit is
("gait: most likely a trot, 80 %"), and --json carries gait_probabilities and gait_belief.

The ranking lists the rollouts by their position in --rollouts (0-based), best first; '='
joins rollouts the user found equally good. Each rollout directory is what `gaitpref rollout`
or `write_rollout` writes (trajectory.npz; its omega is the candidate the prior is centred on).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from gaitpref.cli.checks import non_negative_int, prepare_output_dir
from gaitpref.errors import ConfigError, TrajectoryError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rollouts", nargs="+", required=True, type=Path, metavar="DIR",
                        help="rollout directories (each with trajectory.npz), in index order")
    parser.add_argument("--ranking", required=True,
                        help="indices into --rollouts best first, '=' for ties, e.g. 2,0=1,3")
    parser.add_argument("--k", type=int, default=50, help="sub-segment length in steps (50)")
    parser.add_argument("--segments", choices=["grid", "all", "random"], default="grid",
                        help="segment pairs: starts every --stride steps (grid, default), all "
                             "(T-k)^2 per pair (slow), or --samples random pairs per pair")
    parser.add_argument("--stride", type=int, default=10, help="grid: step between segment starts")
    parser.add_argument("--samples", type=int, default=64, help="random: segment pairs per pair")
    parser.add_argument("--likelihood", choices=["bt", "pl"], default=None,
                        help="bt: Bradley-Terry over segment pairs (default); pl: Plackett-Luce")
    parser.add_argument("--temperature", default=None, metavar="TAU[,TAU...]",
                        help="Bradley-Terry temperature(s); several are weighed by their evidence")
    parser.add_argument("--velocity-prior-sd", type=float, default=None,
                        help="prior sd around the candidates' mean velocity, m/s (default 0.29)")
    parser.add_argument("--pitch-prior-sd", type=float, default=None,
                        help="prior sd around the candidates' mean pitch, rad (default 0.17)")
    parser.add_argument("--gait-prior-count", type=float, default=None,
                        help="pseudo-count added to each gait's number of candidates (default 1)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed (random segments, rollout)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--rollout-out", type=Path, default=None, metavar="DIR",
                        help="also roll out the deployed omega and write it to DIR")
    parser.add_argument("--seconds", type=float, default=None,
                        help="length of the --rollout-out rollout (default: the ranked ones')")
    parser.add_argument("--policy", default="controller", choices=["controller", "learned"],
                        help="policy for --rollout-out")
    parser.add_argument("--video", action="store_true", help="--rollout-out also renders video.mp4")


def _config(args: argparse.Namespace):
    from dataclasses import replace

    from gaitpref.preference.learner import LearnConfig
    from gaitpref.preference.segments import SegmentSpec

    for name in ("k", "stride", "samples"):
        value = getattr(args, name)
        if value < 1:
            raise ConfigError(f"--{name} must be a positive integer, got {value}")
    config = LearnConfig(segments=SegmentSpec(k=args.k, mode=args.segments, stride=args.stride,
                                              samples=args.samples), seed=args.seed)
    overrides = {}
    for field in ("likelihood", "velocity_prior_sd", "pitch_prior_sd", "gait_prior_count"):
        value = getattr(args, field)
        if value is not None:
            overrides[field] = value
    if args.temperature is not None:
        try:
            overrides["temperatures"] = tuple(float(t) for t in args.temperature.split(",") if t.strip())
        except ValueError:
            raise ConfigError(f"--temperature must be numbers separated by commas, got "
                              f"{args.temperature!r}") from None
    return replace(config, **overrides) if overrides else config


def _load(paths: list[Path]):
    from gaitpref.sim.record import load_record

    records = []
    for path in paths:
        if not path.exists():
            raise TrajectoryError(f"rollout directory {path} does not exist")
        if path.is_dir() and not (path / "trajectory.npz").exists():
            raise TrajectoryError(f"rollout directory {path} has no trajectory.npz")
        records.append(load_record(path))
    return records


def _finite(value):
    return value if value is None or math.isfinite(value) else None


def run(args: argparse.Namespace) -> int:
    from gaitpref.preference.ranking import parse_ranking

    n = len(args.rollouts)
    ranking = parse_ranking(args.ranking, n).check_informative()  # before loading anything heavy
    if args.seconds is not None and not 0.1 <= args.seconds <= 600:
        raise ConfigError(f"--seconds must be between 0.1 and 600, got {args.seconds:g}")
    records = _load(list(args.rollouts))  # each validated by load_record; no torch yet
    config = _config(args)  # imports the learner (torch, scipy: seconds)
    if args.rollout_out is not None:
        prepare_output_dir(args.rollout_out, "--rollout-out")

    import torch

    torch.set_num_threads(1)  # (n, T) tensors: threads only add synchronisation
    from gaitpref.preference.learner import features_from_records, fit

    names = [str(p) for p in args.rollouts]
    features, candidates, length = features_from_records(records, names)
    truncated = sorted({len(r["time"]) for r in records}) != [length]
    result = fit(features, ranking, candidates, config)

    rollout_summary = None
    if args.rollout_out is not None:
        from gaitpref.rollout import RolloutSpec, rollout_batch, write_rollout

        dt = float(records[0]["dt"])
        seconds = args.seconds if args.seconds is not None else length * dt
        spec = RolloutSpec(seconds=seconds, seed=args.seed, policy=args.policy)
        record = rollout_batch([result.deployed], spec)[0]
        rollout_summary = write_rollout(record, args.rollout_out, video=args.video,
                                        omega=result.deployed)

    if args.json:
        print(json.dumps(_json_answer(result, names, ranking, length, truncated, args, rollout_summary), indent=2))
    else:
        _print_answer(result, ranking, config, length, truncated, args, rollout_summary)
    return 0


def _json_answer(result, names, ranking, length: int, truncated: bool, args, rollout_summary) -> dict:
    out = result.to_dict()
    out["uncertainty"] = {k: _finite(v) for k, v in out["uncertainty"].items()}
    for g in out["gait_fits"]:
        g.update(velocity_sd=_finite(g["velocity_sd"]), pitch_sd=_finite(g["pitch_sd"]))
    out.update(rollouts=names, ranking=str(ranking), truncated_to=length if truncated else None,
               rollout_out=None if args.rollout_out is None else str(args.rollout_out),
               rollout_summary=rollout_summary)
    return out


def _print_answer(result, ranking, config, length: int, truncated: bool, args, rollout_summary) -> None:
    from gaitpref.task.omega import COMPONENTS, GAITS

    raw = result.omega
    print(f"gait: {result.gait_belief}")
    print(f"deployed omega:       {result.deployed}  ({result.deployed.describe()})")
    print("learned omega (raw):  " + "  ".join(f"{c}={v:.4f}" for c, v in zip(COMPONENTS, raw.as_tuple()))
          + "  (gait weights: P(gait | ranking))")
    print("uncertainty (Laplace sd): " + "  ".join(
        f"{c}={'inf' if not math.isfinite(u) else f'{u:.3f}'}" for c, u in zip(COMPONENTS, result.uncertainty[:2])))
    for g in result.gait_fits:
        print(f"  as a {g.gait:<5}: velocity {g.velocity:+.3f} m/s, pitch {g.pitch:+.3f} rad, "
              f"P {result.gait_probabilities[GAITS.index(g.gait)]:.3f}")
    acc = "n/a (all tied)" if result.accuracy is None else f"{result.accuracy:.3f}"
    print(f"loss {result.loss:.4f} (data {result.data_loss:.4f}); training pairwise accuracy {acc}; "
          f"segment accuracy {result.segment_accuracy:.3f}")
    seg = config.segments
    how = {"grid": f"starts every {seg.stride} steps", "all": "all starts",
           "random": f"{seg.samples} random pairs per pair"}[seg.mode]
    print(f"fit: ranking {ranking}; {result.n_pairs} pairs -> {result.n_comparisons} segment "
          f"comparisons (k={seg.k}, {how}); T={length}"
          f"{' (truncated to the shortest rollout)' if truncated else ''}; "
          f"{result.iterations} iterations, {result.seconds:.2f} s")
    if rollout_summary is not None:
        print(f"rollout of the deployed omega written to {args.rollout_out}: mean velocity "
              f"{rollout_summary['mean_velocity']:.3f} m/s, mean pitch "
              f"{rollout_summary['mean_pitch']:.3f} rad, fell={rollout_summary['fell']}")
