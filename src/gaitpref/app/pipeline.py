"""The app's one adapter onto the rest of gaitpref: candidate generators (language),
preference learning, rollouts and video. Nothing else under gaitpref.app imports those
packages, so an API change there is fixed here.

Rollouts are stored as files named by content hash under `<data_dir>/rollouts/<hash>/`:
trajectory.npz (the full record), poses.json (browser playback), summary.json and, once
rendered, video.mp4. A caller that wants playback at once (`simulate(on_preview=...)`) first
gets the poses of the rollouts' first PREVIEW_SECONDS, simulated on their own: the rollout is
deterministic for a seed and a batch, so that preview is exactly the full rollout's beginning
(checked in tests/app/test_stream.py) and the page plays on without a seam when the rest
arrives. It costs PREVIEW_SECONDS more simulation (rollout_batch has no per-step hook). A rollout is written whole into `.tmp-<hash>-<pid>-<random>/` and renamed
into place, so `<hash>/` either holds all three files or does not exist; a start sweeps the
temp directories of dead processes (a SIGKILL mid-write) and stale render temps."""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import secrets
import shutil
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Collection, Sequence

from functools import lru_cache

import numpy as np

from gaitpref.app.poses import poses_from_qpos
from gaitpref.task.omega import COMPONENTS, GAITS, Omega

log = logging.getLogger("gaitpref.app")

ROLLOUT_SECONDS = 10.0
PREVIEW_SECONDS = 2.0  # simulated first and sent at once: playback starts before the rest exists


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


TMP_PREFIX = ".tmp-"
STALE_RENDER_S = 600  # a render temp this old belongs to no live render (one takes seconds)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def sweep_rollouts(rollout_dir: Path) -> int:
    """Remove what interrupted writes left: temp directories whose writer is dead, rollout
    directories without their summary (written last by servers before the temp-and-rename
    scheme), and old render temps. The number of entries removed."""
    removed = 0
    now_s = time.time()
    for entry in os.scandir(rollout_dir):
        path = Path(entry.path)
        if entry.name.startswith(TMP_PREFIX):
            parts = entry.name.split("-")
            pid = int(parts[2]) if len(parts) > 3 and parts[2].isdigit() else None
            if pid is None or pid == os.getpid() or not _pid_alive(pid):
                shutil.rmtree(path, ignore_errors=True)
                removed += 1
        elif entry.is_dir() and _valid_hash(entry.name):
            if not (path / "summary.json").exists():
                shutil.rmtree(path, ignore_errors=True)
                removed += 1
                continue
            for f in path.iterdir():
                if "tmp" in f.name and now_s - f.stat().st_mtime > STALE_RENDER_S:
                    f.unlink(missing_ok=True)
                    removed += 1
    return removed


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
                 seconds: float = ROLLOUT_SECONDS, render_queue=None, executor=None) -> None:
        """render_queue: where background MP4 renders are queued (the app's Store); None
        renders none in the background (they are still made on request). executor: where
        rollouts are simulated (gaitpref.executor; default this process, one at a time)."""
        from gaitpref.executor import Here

        self.data_dir = Path(data_dir)
        self.rollout_dir = self.data_dir / "rollouts"
        self.rollout_dir.mkdir(parents=True, exist_ok=True)
        swept = sweep_rollouts(self.rollout_dir)
        if swept:
            log.warning("removed %d unfinished rollout write(s) left by a stop", swept)
        self.default_backend = backend
        self.policy_name = policy
        self.seconds = float(seconds)
        self._generators: dict[str, object] = {}
        self._gen_lock = threading.Lock()
        # Rollouts run on the executor's workers, fits here under its local lock; with the
        # default executor both are this process's one lock: one at a time, 2 cores, no thrash.
        self.executor = executor or Here()
        self._embedder = None
        self.videos = None if render_queue is None else VideoRenderer(self.rollout_dir, render_queue)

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

        torch.set_num_threads(1)
        self.generator(self.default_backend)
        if self._embedder is not None:  # loads the sentence-embedding model now, not on request 1
            self._embedder.encode(["warm up"])
        from gaitpref.rollout import RolloutSpec

        from gaitpref.preference.learner import LearnConfig, learn
        from gaitpref.preference.ranking import Ranking

        omegas = [Omega.make(0.1, 0.0, "trot"), Omega.make(-0.1, 0.1, "pace")]
        spec = RolloutSpec(seconds=1.5, policy=self.policy_name)
        with self.executor.local_lock:  # a tiny rollout and fit: the first real ones then run warm
            records = rollout_unit(omegas, spec)
            learn(records, Ranking(((0,), (1,))), LearnConfig())
            poses_from_qpos(records[0]["qpos"][:5], float(records[0]["dt"]))
        self.executor.warm_up(rollout_unit, omegas, spec)  # and each worker's first one
        if self.videos:
            self.videos.start()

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
                ) -> tuple[list[tuple[Omega, str]], dict | None]:
        """(omega, rationale) per candidate, and how well the generator understood the
        description: {"understood": bool, "match": similarity, "nearest": entry} where it
        says (the offline prior), else None."""
        gen = self.generator(backend)
        if hasattr(gen, "propose_detailed"):
            proposal = gen.propose_detailed(description, n, seed)
            extra = proposal.extra or {}
            understanding = None
            if "understood" in extra and extra.get("neighbours"):
                nearest, match = extra["neighbours"][0]
                understanding = {"understood": bool(extra["understood"]), "match": float(match),
                                 "nearest": nearest}
            return [(c.omega, c.rationale) for c in proposal.candidates], understanding
        return [(o, "") for o in gen.propose(description, n, seed)], None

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
            stored = []
            for omega, record in zip(omegas, records):
                digest = content_hash(record)
                directory = self.rollout_dir / digest
                summary_path = directory / "summary.json"
                if summary_path.exists():
                    summary = json.loads(summary_path.read_text())
                else:
                    summary = summarize(record, omega)
                    self._write_rollout(directory, record, summary)
                stored.append(StoredRollout(digest, omega, summary, directory))
        if self.videos:
            self.videos.enqueue([s.hash for s in stored])
        return stored

    def _write_rollout(self, directory: Path, record: dict, summary: dict) -> None:
        """All of a rollout's files, written in a private temp directory renamed into place."""
        from gaitpref.sim.record import save_record

        name = f"{TMP_PREFIX}{directory.name}-{os.getpid()}-{secrets.token_hex(4)}"
        tmp = self.rollout_dir / name
        tmp.mkdir()
        try:
            save_record(record, tmp / "trajectory.npz")
            (tmp / "poses.json").write_text(json.dumps(playback(record), separators=(",", ":")))
            (tmp / "summary.json").write_text(json.dumps(summary, indent=1))
            try:
                os.rename(tmp, directory)
            except OSError:  # there already: the same content (a race) or an old half directory
                if not (directory / "summary.json").exists():
                    shutil.rmtree(directory)
                    os.rename(tmp, directory)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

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


def playback(record: dict) -> dict:
    """A rollout's poses for the browser (see poses.poses_from_qpos)."""
    return poses_from_qpos(record["qpos"], float(record["dt"]), contacts=record["contacts"])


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
    priority, so playback latency is unaffected. The queue is a table of the app's database
    (Store.queue_renders), so a stop loses no pending render: the next start resumes them."""

    def __init__(self, rollout_dir: Path, store) -> None:
        self.rollout_dir = rollout_dir
        self.store = store
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="gaitpref-video", daemon=True)
            self._thread.start()

    def enqueue(self, digests: Sequence[str]) -> None:
        todo = [d for d in digests if not (self.rollout_dir / d / "video.mp4").exists()]
        if todo:
            self.store.queue_renders(todo)
            self._wake.set()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()

    def _run(self) -> None:
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
        except (AttributeError, OSError):
            pass
        while not self._stop.is_set():
            digest = self.store.next_render()
            if digest is None:
                self._wake.wait(timeout=30)
                self._wake.clear()
                continue
            time.sleep(0.5)  # let the request that queued it finish first
            try:
                render_video_file(self.rollout_dir / digest)
            except Exception as exc:  # video is optional; playback never depends on it
                log.warning("video for %s not rendered: %s", digest, exc)
            self.store.render_done(digest)
