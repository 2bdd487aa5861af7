"""LanguageConfig: defaults < gaitpref.toml [language] < GAITPREF_LLM_* env vars < CLI flags."""

from __future__ import annotations

import dataclasses
import math
import os
import re
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from gaitpref.config import coerce, coerce_table, section
from gaitpref.errors import ConfigError
from gaitpref.files import load_toml

BACKENDS = ("offline", "openai", "random")
CONFIG_FILE = "gaitpref.toml"
CACHE_ENV = "GAITPREF_LLM_CACHE"


@dataclass(frozen=True)
class LanguageConfig:
    backend: str = "offline"
    base_url: str = "https://api.openai.com/v1"
    model: str = "gpt-4o-mini"
    api_key_env: str = "OPENAI_API_KEY"  # the *name* of the variable holding the key
    temperature: float = 0.7
    # seconds one call (propose, best guess, revise, rank) may take in all: every request,
    # transport retry and re-ask. Short, for an interactive tool; raise it for a slow server
    timeout_s: float = 25.0
    max_retries: int = 2  # re-asks after an invalid answer; the openai client's transport retries
    cache: bool = True
    n_examples: int = 6  # in-context examples from the behaviour library
    examples: str = "similar"  # "similar" (nearest by embedding) or "fixed" (a spread subset)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> "LanguageConfig":
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend {self.backend!r} is not one of {', '.join(BACKENDS)}")
        if self.examples not in ("similar", "fixed"):
            raise ConfigError(f"examples must be 'similar' or 'fixed', got {self.examples!r}")
        if not self.base_url.startswith(("http://", "https://")):
            raise ConfigError("base_url must start with http:// or https://, got "
                              f"{redact_url(self.base_url)!r}")
        _check_url(self.base_url)
        if not self.model.strip():
            raise ConfigError("model must not be empty")
        if not 0.0 <= self.temperature <= 2.0:
            raise ConfigError(f"temperature must be in [0, 2], got {self.temperature}")
        if not (math.isfinite(self.timeout_s) and 0 < self.timeout_s <= 3600):
            raise ConfigError(f"timeout_s must be in (0, 3600] seconds, got {self.timeout_s}")
        if not 0 <= self.max_retries <= 10:
            raise ConfigError(f"max_retries must be in [0, 10], got {self.max_retries}")
        if not 0 <= self.n_examples <= 50:
            raise ConfigError(f"n_examples must be in [0, 50], got {self.n_examples}")
        return self

    def replace(self, **changes: Any) -> "LanguageConfig":
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})


_USERINFO = re.compile(r"\b([A-Za-z][A-Za-z0-9+.-]*://)[^/@\s]*@")


def redact_url(text: str) -> str:
    """`text` (a URL, or a message holding URLs) without the user:password (or token) of
    any URL: `http://user:pw@host` -> `http://***@host`. For messages and the LLM cache,
    which must never hold a credential."""
    return _USERINFO.sub(r"\1***@", text)


def _check_url(url: str) -> None:
    """A URL httpx can send to: a host, a port in range, no spaces or control characters (else
    the openai client raised httpx's own errors, with a traceback, at the first request)."""
    from urllib.parse import urlsplit

    shown = redact_url(url)
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as exc:
        raise ConfigError(f"base_url {shown!r} is not a valid URL: {exc}") from None
    if not parts.hostname or any(c.isspace() or ord(c) < 32 or ord(c) == 127 for c in url):
        raise ConfigError(f"base_url {shown!r} is not a valid URL: it needs a host and no spaces")
    if port == 0:
        raise ConfigError(f"base_url {shown!r} is not a valid URL: port 0")
    if len(url) > 2000:
        raise ConfigError("base_url is not a valid URL: longer than 2000 characters")


def split_credentials(url: str) -> tuple[str, str | None]:
    """(the URL without its user:password, the percent-decoded "user:password" or None)."""
    from urllib.parse import unquote, urlsplit, urlunsplit

    parts = urlsplit(url)
    if "@" not in parts.netloc:
        return url, None
    userinfo, _, host = parts.netloc.rpartition("@")
    user, sep, password = userinfo.partition(":")
    return urlunsplit(parts._replace(netloc=host)), unquote(user) + sep + unquote(password)


ENV_VARS = {
    "GAITPREF_LLM_BACKEND": "backend",
    "GAITPREF_LLM_BASE_URL": "base_url",
    "GAITPREF_LLM_MODEL": "model",
    "GAITPREF_LLM_API_KEY_ENV": "api_key_env",
    "GAITPREF_LLM_TEMPERATURE": "temperature",
    "GAITPREF_LLM_TIMEOUT_S": "timeout_s",
    "GAITPREF_LLM_MAX_RETRIES": "max_retries",
    CACHE_ENV: "cache",
}


def read_file(path: Path) -> dict[str, Any]:
    """The [language] table of a gaitpref.toml, its values coerced (unknown keys refused)."""
    table = section(load_toml(path, "config file"), "language", str(path))
    return coerce_table(LanguageConfig, table, str(path), "language")


def load_config(path: str | Path | None = None, env: Mapping[str, str] | None = None,
                **overrides: Any) -> LanguageConfig:
    """Build the config. `path` None means ./gaitpref.toml if it exists; overrides that are
    None are ignored (unset CLI flags)."""
    env = os.environ if env is None else env
    values: dict[str, Any] = {}
    file = Path(path) if path is not None else Path.cwd() / CONFIG_FILE
    if path is not None or file.is_file():
        values.update(read_file(file))
    hints = typing.get_type_hints(LanguageConfig)
    for var, name in ENV_VARS.items():
        if env.get(var, "").strip():
            values[name] = coerce(env[var].strip(), hints[name], name, f"${var}")
    for name, value in overrides.items():
        if name not in hints:
            raise ConfigError(f"unknown language option {name!r}")
        if value is not None:
            values[name] = coerce(value, hints[name], name, "option")
    return LanguageConfig(**values)
