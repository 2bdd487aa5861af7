"""`gaitpref bench learn`: time a full preference fit for n = 4, 8, 12 rollouts.

Real rollouts (the gait controller, T = 500 steps = 10 s each) are generated once at the
start and not timed; each timed fit goes from the records of the ranked rollouts to the
learned omega (reward features, segment comparisons, the three gaits' fits in one batched
L-BFGS-B run, their Laplace evidence and P(gait)). The last line is
`learn_seconds_n12=<median>`.
"""

from __future__ import annotations

import sys
import time

from gaitpref.robot.model import CONTROL_DT
from gaitpref.task.envelope import ROLLOUT_SECONDS


def main(argv: list[str] | None = None) -> int:
    from gaitpref.cli.checks import bounded, non_negative_int
    from gaitpref.cli.main import Parser
    from gaitpref.preference.ranking import MAX_ROLLOUTS

    parser = Parser(prog="gaitpref bench learn", description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="4,8,12", help="numbers of ranked rollouts")
    parser.add_argument("--seconds", type=bounded(float, 2, 60), default=ROLLOUT_SECONDS,
                        help="rollout length (default %(default)g s)")
    parser.add_argument("--k", type=bounded(int, 1, 1000), default=50, help="segment length")
    parser.add_argument("--repeats", type=bounded(int, 1, 1000), default=5, help="timed fits per size (median)")
    parser.add_argument("--threads", type=bounded(int, 1, 256), default=1, help="torch intra-op threads (1: these tensors are too small to gain from more)")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    args = parser.parse_args(argv)
    try:
        sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    except ValueError:
        sizes = []
    if not sizes or not all(2 <= s <= MAX_ROLLOUTS for s in sizes):
        parser.error(f"--sizes must be integers in [2, {MAX_ROLLOUTS}] separated by commas, got {args.sizes!r}")
    if args.k * CONTROL_DT >= args.seconds:  # a segment must fit in the rollout
        parser.error(f"--k {args.k} steps is longer than a {args.seconds:g} s rollout")

    import numpy as np
    import torch

    from gaitpref.preference.learner import LearnConfig
    from gaitpref.preference.oracle import OracleUser
    from gaitpref.preference.segments import SegmentSpec
    from gaitpref.preference.synthetic import draw_candidates, draw_target
    from gaitpref.rollout import RolloutSpec, rollout_batch

    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    target = draw_target(rng)
    n_max = max(sizes)
    candidates = draw_candidates(target, n_max, rng)
    t0 = time.perf_counter()
    records = rollout_batch(candidates, RolloutSpec(seconds=args.seconds, seed=args.seed))
    length = len(records[0]["time"])
    print(f"rollouts: {n_max} x {length} steps in {time.perf_counter() - t0:.1f} s (not timed); "
          f"omega*={target}; torch threads {torch.get_num_threads()}")
    config = LearnConfig(segments=SegmentSpec(k=args.k))
    last = None
    for n in sizes:
        last = _timed_fits(records[:n], OracleUser(target), config, args.repeats, args.k)
    if last is not None and 12 in sizes:
        print(f"learn_seconds_n12={last:.4f}")
    elif last is not None:
        print(f"learn_seconds_n{sizes[-1]}={last:.4f}")
    return 0



def _timed_fits(records, oracle, config, repeats: int, k: int) -> float:
    """The median seconds of `repeats` fits of the oracle's ranking of `records` (after one
    untimed warm-up fit: first-call allocations, lazy imports); prints the line for this n."""
    import numpy as np

    from gaitpref.preference.learner import learn

    ranking = oracle.rank(records)
    learn(records, ranking, config)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = learn(records, ranking, config)
        times.append(time.perf_counter() - start)
    median = float(np.median(times))
    print(f"n={len(records)} T={result.length} k={k} pairs={result.n_pairs} "
          f"segment_comparisons={result.n_comparisons} iterations={result.iterations} "
          f"evaluations={result.evaluations} median={median:.3f}s "
          f"min={min(times):.3f}s max={max(times):.3f}s gait: {result.gait_belief}")
    return median


if __name__ == "__main__":
    sys.exit(main())
