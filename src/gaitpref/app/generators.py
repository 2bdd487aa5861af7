"""The candidate generators a server keeps loaded: one per backend, made on first use and
sharing one sentence-embedding model, and what the app asks of them."""

from __future__ import annotations

import logging
import threading

from gaitpref.task.omega import Omega

log = logging.getLogger("gaitpref.app")


class GeneratorCache:
    def __init__(self, default_backend: str) -> None:
        self.default_backend = default_backend
        self.embedder = None
        self._generators: dict[str, object] = {}
        self._lock = threading.Lock()

    def get(self, backend: str | None = None):
        backend = backend or self.default_backend
        with self._lock:
            if backend not in self._generators:
                from gaitpref.language.config import load_config
                from gaitpref.language.factory import make_generator

                config = None
                try:
                    config = load_config()
                except Exception as exc:  # a broken gaitpref.toml must not stop the offline app
                    log.warning("language config not loaded (%s); using defaults", exc)
                if backend in ("offline", "openai") and self.embedder is None:
                    from gaitpref.language.embedder import shared_embedder

                    self.embedder = shared_embedder()
                self._generators[backend] = make_generator(backend, config, embedder=self.embedder)
            return self._generators[backend]

    def warm_up(self) -> None:
        """The default generator made and its embedding model loaded now, not on request 1."""
        self.get()
        if self.embedder is not None:
            self.embedder.encode(["warm up"])

    def propose(self, description: str, n: int, seed: int, backend: str | None = None
                ) -> tuple[list[tuple[Omega, str]], dict | None]:
        """(omega, rationale) per candidate, and how well the generator understood the
        description: {"understood": bool, "match": similarity, "nearest": entry} where it
        says (the offline prior), else None."""
        proposal = self.get(backend).propose_detailed(description, n, seed)
        extra = proposal.extra
        understanding = None
        if "understood" in extra and extra.get("neighbours"):
            nearest, match = extra["neighbours"][0]
            understanding = {"understood": bool(extra["understood"]), "match": float(match),
                             "nearest": nearest}
        return [(c.omega, c.rationale) for c in proposal.candidates], understanding
