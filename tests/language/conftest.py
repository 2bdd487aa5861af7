"""Fixtures for the language tests. Every test runs with GAITPREF_CACHE_DIR in a temporary
directory (never the real user cache); the ONNX export happens once per session."""

from __future__ import annotations

from pathlib import Path

import pytest
from language_helpers import HungServer, start_server

_LLM_VARS = ("OPENAI_API_KEY", "GAITPREF_LLM_CACHE", "GAITPREF_LLM_BASE_URL", "GAITPREF_LLM_MODEL",
             "GAITPREF_LLM_BACKEND", "GAITPREF_LLM_API_KEY_ENV", "GAITPREF_LLM_TEMPERATURE",
             "GAITPREF_LLM_TIMEOUT_S", "GAITPREF_LLM_MAX_RETRIES")


@pytest.fixture(scope="session")
def session_cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("gaitpref-cache")


def _isolate(mp: pytest.MonkeyPatch, root: Path) -> None:
    mp.setenv("GAITPREF_CACHE_DIR", str(root))
    mp.setenv("HF_HUB_OFFLINE", "1")
    mp.setenv("TRANSFORMERS_OFFLINE", "1")
    for var in _LLM_VARS:
        mp.delenv(var, raising=False)


@pytest.fixture(autouse=True)
def _isolated_env(session_cache, monkeypatch) -> None:
    _isolate(monkeypatch, session_cache)


@pytest.fixture(scope="session")
def embedder(session_cache):
    """The process-wide ONNX embedder, exported into the session cache and loaded."""
    from gaitpref.language.embedder import shared_embedder

    with pytest.MonkeyPatch.context() as mp:
        _isolate(mp, session_cache)
        return shared_embedder().load()


@pytest.fixture(scope="session")
def prior(embedder):
    from gaitpref.language.offline import OfflinePrior

    return OfflinePrior(embedder=embedder)


@pytest.fixture
def cache_dir(tmp_path, session_cache, embedder, monkeypatch) -> Path:
    """A fresh cache dir for one test that still shares the exported model (no re-export)."""
    root = tmp_path / "cache"
    root.mkdir()
    (root / "models").symlink_to(session_cache / "models", target_is_directory=True)
    monkeypatch.setenv("GAITPREF_CACHE_DIR", str(root))
    return root


@pytest.fixture
def chat_server():
    chat, server = start_server()
    try:
        yield chat
    finally:
        server.shutdown()
        server.server_close()


@pytest.fixture
def hung_server():
    """The base URL of a server that accepts connections and never answers."""
    server = HungServer()
    try:
        yield server.base_url
    finally:
        server.close()
