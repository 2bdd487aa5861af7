"""The app's one adapter onto the rest of gaitpref: candidate generators (language),
preference learning, rollouts and video. Nothing else under gaitpref.app imports those
packages, so an API change there is fixed here.

Rollouts are stored as files named by content hash under `<data_dir>/rollouts/<hash>/`:
trajectory.npz (the full record), poses.json (browser playback), summary.json and, once
rendered, video.mp4."""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from gaitpref.app.poses import poses_from_qpos
from gaitpref.task.omega import COMPONENTS, Omega

log = logging.getLogger("gaitpref.app")

ROLLOUT_SECONDS = 10.0


@dataclass(frozen=True)
class StoredRollout:
    hash: str
    omega: Omega
    summary: dict
    path: Path  # the rollout's directory


@dataclass(frozen=True)
class Learned:
    omega: Omega
    deployed: Omega
    uncertainty: dict[str, float | None]  # per component; None where the fit is flat
    loss: float
    accuracy: float | None
    seconds: float


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def content_hash(record: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for key in ("omega", "dt", "qpos", "contacts"):
        arr = np.ascontiguousarray(np.asarray(record[key]))
        h.update(key.encode())
        h.update(str(arr.dtype).encode() + str(arr.shape).encode())
        h.update(arr.tobytes())
    return h.hexdigest()[:24]


class Pipeline:
    """Holds what must stay loaded (the embedder, the generators, the policy) for a server."""

    def __init__(self, data_dir: Path, backend: str = "offline", policy: str = "controller",
                 seconds: float = ROLLOUT_SECONDS, videos: bool = True) -> None:
        self.data_dir = Path(data_dir)
        self.rollout_dir = self.data_dir / "rollouts"
        self.rollout_dir.mkdir(parents=True, exist_ok=True)
        self.default_backend = backend
        self.policy_name = policy
        self.seconds = float(seconds)
        self._generators: dict[str, object] = {}
        self._gen_lock = threading.Lock()
        self._compute = threading.Lock()  # one simulation / fit at a time: 2 cores, no thrash
        self._embedder = None
        self._policy = None
        self.videos = VideoRenderer(self.rollout_dir) if videos else None

    # set-up -------------------------------------------------------------------------------
    def warm_up(self) -> None:
        """Load the default generator (embedding model), the policy and MuJoCo once, so the
        first request is as fast as the rest."""
        self.generator(self.default_backend)
        if self._embedder is not None:  # loads the sentence-embedding model now, not on request 1
            self._embedder.encode(["warm up"])
        from gaitpref.rollout import RolloutSpec, rollout_batch

        from gaitpref.preference.learner import LearnConfig, learn
        from gaitpref.preference.ranking import Ranking

        with self._compute:  # a tiny rollout and fit: the first real ones then run warm
            records = rollout_batch([Omega.make(0.1, 0.0, "trot"), Omega.make(-0.1, 0.1, "pace")],
                                    RolloutSpec(seconds=1.5, policy=self.policy_name),
                                    policy=self._get_policy())
            learn(records, Ranking(((0,), (1,))), LearnConfig())
            poses_from_qpos(records[0]["qpos"][:5], float(records[0]["dt"]))
        if self.videos:
            self.videos.start()

    def _get_policy(self):
        if self._policy is None:
            from gaitpref.policies.base import make_policy

            self._policy = make_policy(self.policy_name)
        return self._policy

    def generator(self, backend: str | None = None):
        backend = backend or self.default_backend
        with self._gen_lock:
            if backend not in self._generators:
                from gaitpref.language.factory import make_generator

                config = None
                try:
                    from gaitpref.language.config import load_config

                    config = load_config()
                except Exception as exc:  # a broken gaitpref.toml must not stop the offline app
                    log.warning("language config not loaded (%s); using defaults", exc)
                if backend in ("offline", "openai") and self._embedder is None:
                    from gaitpref.language.embedder import shared_embedder

                    self._embedder = shared_embedder()
                self._generators[backend] = make_generator(backend, config, embedder=self._embedder)
            return self._generators[backend]

    # candidates ----------------------------------------------------------------------------
    def propose(self, description: str, n: int, seed: int, backend: str | None = None
                ) -> list[tuple[Omega, str]]:
        gen = self.generator(backend)
        if hasattr(gen, "propose_detailed"):
            proposal = gen.propose_detailed(description, n, seed)
            return [(c.omega, c.rationale) for c in proposal.candidates]
        return [(o, "") for o in gen.propose(description, n, seed)]

    def refine(self, learned: Learned, n: int, seed: int) -> list[tuple[Omega, str]]:
        """The next round's candidates, chosen from what was learned by the same rule as the
        study's lgpl-refine (`gaitpref.preference.refine.next_candidates`)."""
        from gaitpref.preference.refine import Belief, next_candidates

        return next_candidates(Belief.from_stored(learned.omega, learned.uncertainty), n, seed)

    # rollouts -----------------------------------------------------------------------------
    def simulate(self, omegas: Sequence[Omega], seed: int = 0) -> list[StoredRollout]:
        from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
        from gaitpref.sim.record import save_record

        with self._compute:
            records = rollout_batch(list(omegas), RolloutSpec(seconds=self.seconds, seed=seed,
                                                              policy=self.policy_name),
                                    policy=self._get_policy())
            stored = []
            for omega, record in zip(omegas, records):
                digest = content_hash(record)
                directory = self.rollout_dir / digest
                summary_path = directory / "summary.json"
                if summary_path.exists():
                    summary = json.loads(summary_path.read_text())
                else:
                    directory.mkdir(parents=True, exist_ok=True)
                    save_record(record, directory / "trajectory.npz")
                    poses = poses_from_qpos(record["qpos"], float(record["dt"]),
                                            contacts=record["contacts"])
                    _atomic_write(directory / "poses.json", json.dumps(poses, separators=(",", ":")))
                    summary = summarize(record, omega)
                    _atomic_write(summary_path, json.dumps(summary, indent=1))  # written last
                stored.append(StoredRollout(digest, omega, summary, directory))
        if self.videos:
            for s in stored:
                self.videos.enqueue(s.hash)
        return stored

    def rollout_exists(self, digest: str) -> bool:
        return _valid_hash(digest) and (self.rollout_dir / digest / "summary.json").exists()

    def poses_path(self, digest: str) -> Path | None:
        path = self.rollout_dir / digest / "poses.json"
        return path if _valid_hash(digest) and path.exists() else None

    def video_path(self, digest: str, render: bool = True) -> Path | None:
        """The MP4 of a rollout, rendering it now if it is not there yet."""
        if not self.rollout_exists(digest):
            return None
        path = self.rollout_dir / digest / "video.mp4"
        if not path.exists() and render:
            render_video_file(self.rollout_dir / digest)
        return path if path.exists() else None

    # learning -----------------------------------------------------------------------------
    def learn(self, digests: Sequence[str], groups: Sequence[Sequence[int]], seed: int = 0
              ) -> Learned:
        """Fit omega to a ranking of the stored rollouts (groups of indices into `digests`,
        best first; a group is a tie)."""
        from gaitpref.preference.learner import LearnConfig, learn
        from gaitpref.preference.ranking import Ranking
        from gaitpref.sim.record import load_record

        records = [load_record(self.rollout_dir / d) for d in digests]
        ranking = Ranking(tuple(tuple(int(i) for i in g) for g in groups))
        with self._compute:
            result = learn(records, ranking, LearnConfig(seed=seed))
        unc = {}
        for name, u in zip(COMPONENTS, result.uncertainty):
            unc[name] = float(u) if math.isfinite(u) else None
        return Learned(result.omega, result.deployed, unc, float(result.loss),
                       None if result.accuracy is None else float(result.accuracy),
                       float(result.seconds))

    def close(self) -> None:
        if self.videos:
            self.videos.stop()


def _valid_hash(digest: str) -> bool:
    return isinstance(digest, str) and len(digest) == 24 and all(c in "0123456789abcdef" for c in digest)


_render_lock = threading.Lock()


def render_video_file(directory: Path) -> Path:
    """Render `directory/video.mp4` from its trajectory (slow on a CPU: ~5 s per 10 s)."""
    from gaitpref.sim.record import load_record
    from gaitpref.sim.render import render_video

    target = directory / "video.mp4"
    with _render_lock:
        if not target.exists():
            render_video(load_record(directory), target)
    return target


class VideoRenderer:
    """Renders MP4s for export and the user study in a background thread at the lowest CPU
    priority, so playback latency is unaffected."""

    def __init__(self, rollout_dir: Path) -> None:
        self.rollout_dir = rollout_dir
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="gaitpref-video", daemon=True)
            self._thread.start()

    def enqueue(self, digest: str) -> None:
        self._queue.put(digest)

    def stop(self) -> None:
        if self._thread is not None:
            self._queue.put(None)

    def _run(self) -> None:
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
        except (AttributeError, OSError):
            pass
        while True:
            digest = self._queue.get()
            if digest is None:
                return
            time.sleep(0.5)  # let the request that queued it finish first
            try:
                render_video_file(self.rollout_dir / digest)
            except Exception as exc:  # video is optional; playback never depends on it
                log.warning("video for %s not rendered: %s", digest, exc)
