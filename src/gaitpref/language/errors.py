"""Typed errors of the language layer. All derive from GaitprefError, so the CLI prints them
as one line with exit code 2 and never a traceback."""

from __future__ import annotations

from gaitpref.errors import GaitprefError


class LanguageError(GaitprefError):
    """A request to the language layer is malformed (bad n, bad summaries, bad library)."""


class EmbedderError(LanguageError):
    """The sentence-embedding model could not be loaded, exported or run."""


class LLMError(LanguageError):
    """The LLM backend failed: unreachable, rejected, timed out, or never gave a valid answer."""


class LLMAuthError(LLMError):
    """The server rejected the credentials (HTTP 401/403): retrying cannot help."""


class LLMTimeoutError(LLMError):
    """No answer within the timeout, on every try."""


class LLMConnectionError(LLMError):
    """The server could not be reached, on every try."""


class LLMResponseError(LLMError):
    """The model answered, but never with a valid answer within the retries."""


class LLMRefusalError(LLMResponseError):
    """The model declined to answer."""
