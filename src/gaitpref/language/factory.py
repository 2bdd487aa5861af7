"""make_generator: one place that maps a backend name to a CandidateGenerator."""

from __future__ import annotations

from gaitpref.errors import ConfigError
from gaitpref.language.base import CandidateGenerator
from gaitpref.language.config import BACKENDS, LanguageConfig


def make_generator(backend: str | None = None, config: LanguageConfig | None = None, *,
                   embedder=None, library=None, seed: int = 0) -> CandidateGenerator:
    """backend None means config.backend. A server passes its own loaded embedder so the model
    stays in memory across requests."""
    config = config or LanguageConfig()
    backend = backend or config.backend
    if backend == "offline":
        from gaitpref.language.offline import OfflinePrior

        return OfflinePrior(library=library, embedder=embedder)
    if backend == "openai":
        from gaitpref.language.llm import LLMGenerator

        return LLMGenerator(config.replace(backend="openai"), library=library, embedder=embedder)
    if backend == "random":
        from gaitpref.language.random_gen import RandomGenerator

        return RandomGenerator(seed=seed)
    raise ConfigError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
