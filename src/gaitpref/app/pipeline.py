"""The app's one adapter onto the rest of gaitpref: candidate generators (language),
preference learning, rollouts and video. Nothing else under gaitpref.app imports those
packages, so an API change there is fixed here. It stands on three parts: the generator
cache (gaitpref.app.generators), the rollout store (gaitpref.app.rollouts) and the video
renderer (gaitpref.app.renderer).

A caller that wants playback at once (`simulate(on_preview=...)`) first gets the poses of the
rollouts' first PREVIEW_SECONDS, simulated on their own: the rollout is deterministic for a
seed and a batch, so that preview is exactly the full rollout's beginning (checked in
tests/app/test_stream.py) and the page plays on without a seam when the rest arrives. It
costs PREVIEW_SECONDS more simulation (rollout_batch has no per-step hook)."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Callable, Collection, Sequence

import numpy as np

from gaitpref.app.generators import GeneratorCache
from gaitpref.app.poses import poses_from_qpos
from gaitpref.app.renderer import VideoRenderer, render_video_file
from gaitpref.app.rollouts import RolloutStore, StoredRollout, playback
from gaitpref.task.envelope import ROLLOUT_SECONDS
from gaitpref.task.omega import COMPONENTS, GAITS, Omega

log = logging.getLogger("gaitpref.app")

PREVIEW_SECONDS = 2.0  # simulated first and sent at once: playback starts before the rest exists


@dataclass(frozen=True)
class Learned:
    omega: Omega
    deployed: Omega
    uncertainty: dict[str, float | None]  # per component; None where the fit is flat
    loss: float
    accuracy: float | None  # the agreement shown: learner.shown_agreement (None: only ties)
    seconds: float
    # P(gait) from the learner where it gives one ({trot, pace, bound} -> probability); None
    # from a learner that does not
    gait_probabilities: dict[str, float] | None = None


@lru_cache(maxsize=None)
def process_policy(name: str):
    """This process's one policy of that name, loaded once. A policy starts afresh at each
    episode (observation time 0), so one serves every batch."""
    from gaitpref.policies.base import make_policy

    return make_policy(name)


def rollout_unit(omegas: Sequence[Omega], spec) -> list[dict[str, np.ndarray]]:
    """The app's unit of simulation work, wherever its executor runs it (gaitpref.executor):
    a batch of omegas rolled out with one spec and seed by the process's policy. (Here, not in
    gaitpref.rollout: a change there would start every study's rollout cache afresh.)"""
    from gaitpref.rollout import rollout_batch

    return rollout_batch(list(omegas), spec, policy=process_policy(spec.policy))


def gait_probabilities_of(result) -> dict[str, float] | None:
    """The learner's gait probabilities in the app's form, if its result carries them (a
    mapping by gait name or a sequence in GAITS order); None otherwise or if malformed."""
    raw = getattr(result, "gait_probabilities", None)
    if raw is None:
        return None
    try:
        items = dict(raw) if hasattr(raw, "keys") else dict(zip(GAITS, list(np.asarray(raw, float))))
        probs = {g: float(items[g]) for g in GAITS}
    except (KeyError, TypeError, ValueError):
        log.warning("the learner's gait_probabilities are not {trot, pace, bound}: %r", raw)
        return None
    if not all(math.isfinite(p) and 0 <= p <= 1 for p in probs.values()):
        return None
    return probs


def robot_command_json(omega: Omega) -> dict:
    """What to tell a real Pupper v3 to play `omega` (gaitpref.deploy.commands)."""
    from gaitpref.deploy.commands import robot_command

    return robot_command(omega).to_json()


class Pipeline:
    """Holds what must stay loaded (the embedder, the generators, the policy) for a server."""

    def __init__(self, data_dir: Path, backend: str = "offline", policy: str = "controller",
                 seconds: float = ROLLOUT_SECONDS, render_queue=None, executor=None) -> None:
        """render_queue: where background MP4 renders are queued (the app's Store); None
        renders none in the background (they are still made on request). executor: where
        rollouts are simulated (gaitpref.executor; default this process, one at a time)."""
        from gaitpref.executor import Here

        self.rollouts = RolloutStore(Path(data_dir) / "rollouts")
        self.generators = GeneratorCache(backend)
        self.policy_name = policy
        self.seconds = float(seconds)
        # Rollouts run on the executor's workers, fits here under its local lock; with the
        # default executor both are this process's one lock: one at a time, 2 cores, no thrash.
        self.executor = executor or Here()
        self.videos = None if render_queue is None else VideoRenderer(self.rollouts.dir, render_queue)

    # set-up -------------------------------------------------------------------------------
    def warm_up(self) -> None:
        """Load the default generator (embedding model), the policy and MuJoCo once, so the
        first request is as fast as the rest.

        One torch thread: the server's tensors are tiny (a batch of 1-9 policy steps, a fit
        over a few rollouts), and a second intra-op thread only adds synchronisation. Measured
        on the project's loaded 2-core machine: a 10 s rollout of the learned behaviour 0.77 s
        with one thread vs 5.7 s with two, a fit 0.11 s vs 1.4 s, 4 candidates 1.0-2.0 s either
        way (gaitpref learn does the same)."""
        import torch

        from gaitpref.preference.learner import LearnConfig, learn
        from gaitpref.preference.ranking import Ranking
        from gaitpref.rollout import RolloutSpec

        torch.set_num_threads(1)
        self.generators.warm_up()
        omegas = [Omega.make(0.1, 0.0, "trot"), Omega.make(-0.1, 0.1, "pace")]
        spec = RolloutSpec(seconds=1.5, policy=self.policy_name)
        with self.executor.local_lock:  # a tiny rollout and fit: the first real ones then run warm
            records = rollout_unit(omegas, spec)
            learn(records, Ranking(((0,), (1,))), LearnConfig())
            poses_from_qpos(records[0]["qpos"][:5], float(records[0]["dt"]))
        self.executor.warm_up(rollout_unit, omegas, spec)  # and each worker's first one
        if self.videos:
            self.videos.start()

    # candidates ----------------------------------------------------------------------------
    def refine(self, learned: Learned, n: int, seed: int,
               seen_gaits: Collection[str] | None = None) -> list[tuple[Omega, str]]:
        """The next round's candidates, chosen from what was learned by the same rule as the
        study's lgpl-refine (`gaitpref.preference.refine.next_candidates`); `seen_gaits`, the
        gaits of the candidates shown so far, each get a probe when missing."""
        from gaitpref.preference.refine import Belief, next_candidates

        return next_candidates(Belief.from_stored(learned.omega, learned.uncertainty,
                                                  learned.gait_probabilities), n, seed,
                               seen_gaits=seen_gaits)

    # rollouts -----------------------------------------------------------------------------
    def busy(self) -> bool:
        """Whether every simulation worker is taken now (a new simulation would wait)."""
        return self.executor.busy()

    def simulate(self, omegas: Sequence[Omega], seed: int = 0,
                 on_preview: Callable[[list[dict]], None] | None = None) -> list[StoredRollout]:
        """Simulate and store the rollouts of `omegas`. on_preview(poses), one playback dict
        per omega, is called as soon as their first PREVIEW_SECONDS exist (with the whole
        rollouts' poses when they are no longer than that). A worker lost under it raises
        gaitpref.errors.WorkerLost, and nothing is stored."""
        from gaitpref.rollout import RolloutSpec, summarize

        spec = RolloutSpec(seconds=self.seconds, seed=seed, policy=self.policy_name)
        with self.executor.slot() as worker:
            if on_preview is not None and self.seconds > PREVIEW_SECONDS:
                head = worker.run(rollout_unit, list(omegas), replace(spec, seconds=PREVIEW_SECONDS))
                on_preview([playback(r) for r in head])
            records = worker.run(rollout_unit, list(omegas), spec)
            if on_preview is not None and self.seconds <= PREVIEW_SECONDS:
                on_preview([playback(r) for r in records])
            stored = [self.rollouts.store(omega, record, summarize)
                      for omega, record in zip(omegas, records)]
        if self.videos:
            self.videos.enqueue([s.hash for s in stored])
        return stored

    def video_path(self, digest: str) -> Path:
        """The MP4 of a stored rollout, rendered now if it is not there yet."""
        return render_video_file(self.rollouts.dir / digest)

    # learning -----------------------------------------------------------------------------
    def learn(self, digests: Sequence[str], groups: Sequence[Sequence[int]], seed: int = 0
              ) -> Learned:
        """Fit omega to a ranking of the stored rollouts (groups of indices into `digests`,
        best first; a group is a tie)."""
        from gaitpref.preference.learner import LearnConfig, learn
        from gaitpref.preference.ranking import Ranking

        records = self.rollouts.records(digests)
        ranking = Ranking(tuple(tuple(int(i) for i in g) for g in groups))
        with self.executor.local_lock:
            result = learn(records, ranking, LearnConfig(seed=seed))
        unc = {}
        for name, u in zip(COMPONENTS, result.uncertainty):
            unc[name] = float(u) if math.isfinite(u) else None
        return Learned(result.omega, result.deployed, unc, float(result.loss),
                       None if result.agreement is None else float(result.agreement),
                       float(result.seconds), gait_probabilities_of(result))

    def close(self) -> None:
        if self.videos:
            self.videos.stop()
