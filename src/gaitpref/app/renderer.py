"""Rollout videos: an MP4 rendered from a stored rollout's trajectory, on request (export,
the user study) or in the background for every new rollout."""

from __future__ import annotations

import logging
import os
import threading
import time
from pathlib import Path
from typing import Sequence

log = logging.getLogger("gaitpref.app")

_render_lock = threading.Lock()


def render_video_file(directory: Path) -> Path:
    """`directory/video.mp4`, rendered from its trajectory if it is not there yet (slow on a
    CPU: ~5 s per 10 s)."""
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
