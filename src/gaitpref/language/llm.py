"""The LLM backend: any server speaking OpenAI chat-completions (OpenAI, Ollama, vLLM,
llama.cpp's server), through the `openai` client, with record/replay on disk.

One deadline, `timeout_s` (default 25 s), bounds a whole call (propose, best guess, revise,
rank): every request, transport retry and re-ask. Two kinds of retry, each up to
config.max_retries: transport (HTTP 408/409/429/5xx, timeouts, connection errors), done by the
openai client itself (its `max_retries`, exponential backoff from 0.5 s with jitter, Retry-After
honoured: openai/_base_client.py `request` and `_retry_plan`, _constants.py), and validation
(the model answered but the answer is unusable: it is re-asked with the error). 401/403 and
other 4xx fail at once. The openai client's `timeout` applies to each HTTP attempt separately
and retries start afresh, so the deadline is kept here: each request runs on a worker thread
that is waited for only until the deadline. Errors never carry a credential: the API key, a
`Bearer` token or the user:password of a base URL (`redact`).
"""

from __future__ import annotations

import base64
import os
import re
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable, Sequence, TypeVar

from gaitpref.language import prompt
from gaitpref.language.base import (Candidate, ProposeMixin, Proposal, check_description,
                                    check_n)
from gaitpref.language.cache import RecordStore
from gaitpref.errors import ConfigError
from gaitpref.language.config import LanguageConfig, redact_url, split_credentials
from gaitpref.language.errors import (LLMAuthError, LLMConnectionError, LLMError,
                                      LLMRefusalError, LLMResponseError, LLMTimeoutError)
from gaitpref.language.library import Library, load_library
from gaitpref.language.parse import InvalidAnswer, Refusal, one_line, parse_candidates, parse_ranking
from gaitpref.language.summaries import parse_summaries
from gaitpref.task.omega import Omega

T = TypeVar("T")
MISSING_KEY = "not-set"  # local servers ignore the key; OpenAI answers 401, reported clearly
NOTICE_AFTER_S = 5.0  # a wait this long gets a line on stderr saying what it waits for
CONNECT_TIMEOUT_S = 5.0  # the openai client's own default for connecting
# Bearer tokens and OpenAI-style keys, wherever a server echoes them (headers, error bodies)
_TOKEN = re.compile(r"(?i)\b(bearer|basic)\s+[^\s\"',;]+|\bsk-[A-Za-z0-9_\-]{6,}")


def redact(text: str, secrets: Sequence[str] = ()) -> str:
    """`text` with each secret (also base64-encoded, as HTTP Basic sends it), any Bearer/Basic
    credential, any sk-... key and any URL's user:password replaced by ***."""
    for secret in sorted(set(secrets), key=len, reverse=True):  # the longest first
        if secret and len(secret) >= 4:
            text = text.replace(secret, "***")
            text = text.replace(base64.b64encode(secret.encode()).decode(), "***")
    text = _TOKEN.sub(lambda m: f"{m.group(1)} ***" if m.group(1) else "sk-***", text)
    return redact_url(text)


@dataclass(frozen=True)
class ChatReply:
    content: str | None
    refusal: str | None = None
    finish_reason: str | None = None
    cached: bool = False


def _stderr_notice(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


class ChatClient:
    """One chat-completions endpoint. The record/replay key is the whole request: base URL
    (a model name means different weights on different servers; stored without credentials),
    model, messages, temperature and seed. Only answers are recorded, never errors, so a failed
    exchange is retried on the next run. `notice` gets the line said when a wait is long."""

    def __init__(self, config: LanguageConfig, store: RecordStore | None = None,
                 notice: Callable[[str], None] = _stderr_notice) -> None:
        self.config = config
        self.base_url, self._userinfo = split_credentials(config.base_url.rstrip("/"))
        self.headers = auth_headers(config, self._userinfo, self._key())
        self.where = redact_url(config.base_url.rstrip("/"))  # what messages and the cache show
        self.store = store if store is not None else (RecordStore() if cache_enabled(config) else None)
        self.notice = notice
        self.requests_sent = 0  # calls sent to the server, not replayed (each may be retried)
        self._client = None
        self._noticed: float | None = None  # the deadline whose long wait was announced

    def _key(self) -> str:
        return os.environ.get(self.config.api_key_env, "").strip()

    def secrets(self) -> list[str]:
        """What no message, log line or cache entry may hold: the key, the URL's user:password
        and its password alone."""
        user, _, password = (self._userinfo or "").partition(":")
        return [self._key(), f"{user}:{password}", password or user]

    def _openai(self):
        if self._client is None:
            import openai

            # the URL goes without its user:password: httpx would send them as Basic in place
            # of the Bearer key; auth_headers says which of the two a request carries
            self._client = openai.OpenAI(api_key=self._key() or MISSING_KEY, base_url=self.base_url,
                                         max_retries=self.config.max_retries,
                                         default_headers=self.headers)
        return self._client

    def deadline(self) -> float:
        """The monotonic time by which a call that starts now must end."""
        return time.monotonic() + self.config.timeout_s

    def request(self, messages: Sequence[dict], seed: int) -> dict:
        return {"base_url": self.where, "model": self.config.model,
                "messages": [dict(m) for m in messages],
                "temperature": self.config.temperature, "seed": int(seed)}

    def complete(self, messages: Sequence[dict], seed: int = 0,
                 deadline: float | None = None) -> ChatReply:
        req = self.request(messages, seed)
        if self.store is not None:
            hit = self.store.get(req)
            if hit is not None:
                return ChatReply(hit.get("content"), hit.get("refusal"), hit.get("finish_reason"),
                                 cached=True)
        reply = self._send(req, self.deadline() if deadline is None else deadline)
        if self.store is not None:
            self.store.put(req, {"content": reply.content, "refusal": reply.refusal,
                                 "finish_reason": reply.finish_reason})
        return reply

    def _deadline_error(self) -> LLMTimeoutError:
        return LLMTimeoutError(f"no answer from {self.where} (model {self.config.model!r}) within "
                               f"{self.config.timeout_s:g} s (timeout_s)")

    def _send(self, req: dict, deadline: float) -> ChatReply:
        import openai

        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise self._deadline_error()
        client = self._openai()
        timeout = openai.Timeout(remaining, connect=min(CONNECT_TIMEOUT_S, remaining))
        outcome: dict = {}

        def call() -> None:
            try:
                outcome["response"] = client.chat.completions.create(
                    model=req["model"], messages=req["messages"], temperature=req["temperature"],
                    seed=req["seed"], timeout=timeout)
            except BaseException as exc:  # handed to the waiting thread
                outcome["error"] = exc

        # a daemon: if the deadline passes, the thread is left to its own timeout (which ends
        # by the deadline, or a retry's after it) and never holds up the process's exit
        worker = threading.Thread(target=call, name="gaitpref-llm", daemon=True)
        self.requests_sent += 1
        worker.start()
        # said once per call, NOTICE_AFTER_S after it started (re-asks included)
        notice_at = deadline - self.config.timeout_s + NOTICE_AFTER_S
        worker.join(max(0.0, min(deadline, notice_at) - time.monotonic()))
        if worker.is_alive() and time.monotonic() < deadline:
            if self._noticed != deadline:
                self._noticed = deadline
                self.notice(f"gaitpref: waiting for model {self.config.model!r} at {self.where} "
                            f"(gives up after {self.config.timeout_s:g} s: timeout_s)")
            worker.join(max(0.0, deadline - time.monotonic()))
        if worker.is_alive():
            raise self._deadline_error()
        if "error" in outcome:
            raise self._typed(outcome["error"], req) from None
        return self._reply(outcome["response"])

    def _reply(self, resp) -> ChatReply:
        """The answer's text, checked against the protocol (the openai client hands on a body
        that is not JSON as a str, and one of the wrong shape unvalidated) and with every
        credential the server may have echoed into it redacted, before anything parses,
        re-asks with, prints or caches it."""
        off_protocol = self._off_protocol
        if not hasattr(resp, "choices"):
            raise off_protocol("the answer is not a JSON object" if isinstance(resp, (str, bytes))
                               else f"the answer is a {type(resp).__name__}")
        choices = resp.choices
        if not choices:
            return ChatReply(None, None, None)
        try:
            choice = choices[0]
            msg = choice.message
            fields = (msg.content, getattr(msg, "refusal", None), choice.finish_reason)
        except (AttributeError, IndexError, KeyError, TypeError):
            raise off_protocol("'choices' is not a list of messages") from None
        if not all(v is None or isinstance(v, str) for v in fields):
            raise off_protocol("a message's content, refusal or finish_reason is not text")
        content, refusal, finish = (None if v is None else redact(v, self.secrets()) for v in fields)
        return ChatReply(content, refusal, finish)

    def _off_protocol(self, what: str) -> LLMResponseError:
        return LLMResponseError(f"{self.where} did not answer in the chat-completions protocol: {what}")

    def _typed(self, exc: BaseException, req: dict) -> BaseException:
        """The gaitpref error for what the openai client raised (after its own retries)."""
        import openai

        where, tries = self.where, 1 + self.config.max_retries
        said = lambda e: one_line(redact(str(getattr(e, "message", e)), self.secrets()), 160)  # noqa: E731
        if isinstance(exc, (openai.AuthenticationError, openai.PermissionDeniedError)):
            hint = (f"${self.config.api_key_env} is not set" if not self._key()
                    else f"check ${self.config.api_key_env}")
            return LLMAuthError(f"{where} rejected the API key (HTTP {exc.status_code}); {hint}")
        if isinstance(exc, openai.NotFoundError):
            return LLMError(f"{where}: model {req['model']!r} or the chat-completions endpoint "
                            "was not found (HTTP 404)")
        if isinstance(exc, (openai.RateLimitError, openai.InternalServerError)):
            return LLMError(f"the LLM server at {where} kept failing (HTTP {exc.status_code}, "
                            f"{tries} tries)")
        if isinstance(exc, openai.APIStatusError):
            return LLMError(f"{where} refused the request (HTTP {exc.status_code}): {said(exc)}")
        if isinstance(exc, openai.APITimeoutError):  # before APIConnectionError: a subclass
            return self._deadline_error()
        if isinstance(exc, openai.APIConnectionError):
            return LLMConnectionError(f"cannot reach the LLM server at {where} ({tries} tries)")
        if isinstance(exc, openai.OpenAIError):  # e.g. a response that is not chat-completions
            return LLMError(f"{where} gave an unusable response: {said(exc)}")
        if isinstance(exc, ValueError):  # a JSON content type over a body that is not JSON
            return self._off_protocol("the answer is not valid JSON")
        if isinstance(exc, RecursionError):
            return self._off_protocol("the answer is nested too deeply")
        if type(exc).__module__.split(".")[0] in ("httpx", "httpx2", "httpcore", "h11"):  # e.g. a bad IDNA host
            return LLMConnectionError(f"cannot send a request to {where}: {said(exc)}")
        return exc  # not the client's: a bug, raised as it is


def auth_headers(config: LanguageConfig, userinfo: str | None, key: str) -> dict[str, str]:
    """The Authorization a request carries: the API key as Bearer (the openai client's own),
    or, given a base URL with user:password and no key, HTTP Basic from them. Both at once is
    refused: a request has one Authorization header, and httpx silently sent the URL's Basic
    in place of the key."""
    if not userinfo:
        return {}
    where = redact_url(config.base_url)
    if key:
        raise ConfigError(f"base_url {where} holds a user:password and ${config.api_key_env} is set; a "
                          "request carries one Authorization header: drop the user:password from the "
                          f"URL to send the key, or unset ${config.api_key_env} to send them as HTTP Basic")
    user, _, password = userinfo.partition(":")
    return {"Authorization": "Basic " + base64.b64encode(f"{user}:{password}".encode()).decode()}


def cache_enabled(config: LanguageConfig) -> bool:
    # The env var wins even over a config that says on: it is the quick way to turn it off.
    env = os.environ.get("GAITPREF_LLM_CACHE", "").strip().lower()
    return config.cache and env not in {"off", "0", "false", "no"}


class LLMGenerator(ProposeMixin):
    name = "openai"

    def __init__(self, config: LanguageConfig | None = None, *, library: Library | None = None,
                 embedder=None, client: ChatClient | None = None) -> None:
        self.config = config or LanguageConfig(backend="openai")
        self.library = library or load_library()
        self._embedder = embedder
        self.client = client or ChatClient(self.config)

    # helpers ----------------------------------------------------------------------------------
    def examples(self, description: str):
        k = self.config.n_examples
        if k == 0:
            return []
        if self.config.examples == "fixed":
            return self.library.fixed_subset(k)
        if self._embedder is None:
            from gaitpref.language.embedder import shared_embedder

            self._embedder = shared_embedder()
        return [nb.behaviour for nb in self.library.nearest(description, self._embedder, k)]

    def _ask(self, messages: list[dict], parse: Callable[[str | None], T], seed: int) -> T:
        """Send; on an unusable answer, re-ask with the error, up to max_retries times, all
        within one deadline."""
        messages = list(messages)
        tries = 1 + self.config.max_retries
        deadline = self.client.deadline()
        last: InvalidAnswer | None = None
        for _ in range(tries):
            reply = self.client.complete(messages, seed, deadline)
            try:
                if reply.refusal:
                    raise Refusal(f"the model declined: {one_line(reply.refusal, 160)}")
                if reply.finish_reason == "content_filter":
                    raise Refusal("the server's content filter stopped the answer")
                return parse(reply.content)
            except InvalidAnswer as exc:
                last = exc
                messages += [{"role": "assistant", "content": reply.content or ""},
                             prompt.reask_message(str(exc))]
        kind = LLMRefusalError if isinstance(last, Refusal) else LLMResponseError
        raise kind(f"the model gave no valid answer in {tries} tries; last: {last}")

    # the interface ----------------------------------------------------------------------------
    def propose_detailed(self, description: str, n: int, seed: int = 0) -> Proposal:
        description = check_description(description)
        check_n(n)
        msgs = prompt.propose_messages(description, n, self.examples(description))
        parsed = self._ask(msgs, lambda text: parse_candidates(text, n), seed)
        cands = tuple(Candidate(o, note, "llm") for o, note in zip(parsed.omegas, parsed.notes))
        return Proposal(description, self.name, cands, reasoning=parsed.reasoning)

    def best_guess(self, description: str) -> Omega:
        description = check_description(description)
        msgs = prompt.best_guess_messages(description, self.examples(description))
        return self._ask(msgs, lambda text: parse_candidates(text, 1), 0).omegas[0]

    def revise(self, description: str, current_omega: Omega, feedback_text: str) -> Omega:
        description = check_description(description)
        feedback = check_description(feedback_text)
        msgs = prompt.revise_messages(description, current_omega.deployed(), feedback,
                                      self.examples(description))
        return self._ask(msgs, lambda text: parse_candidates(text, 1), 0).omegas[0]

    def rank(self, description: str, summaries: Sequence[dict]) -> list[int]:
        description = check_description(description)
        figures = [m.figures() for m in parse_summaries(summaries)]
        msgs = prompt.rank_messages(description, figures)
        return self._ask(msgs, lambda text: parse_ranking(text, len(figures))[0], 0)
