"""The LLM backend: any server speaking OpenAI chat-completions (OpenAI, Ollama, vLLM,
llama.cpp's server), through the `openai` client, with record/replay on disk.

Two kinds of retry, each up to config.max_retries: transport (HTTP 5xx/429, timeouts,
connection errors: the same request again after a short backoff) and validation (the model
answered but the answer is unusable: it is re-asked with the error). 401/403 fail at once.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Callable, Sequence, TypeVar

from gaitpref.language import prompt
from gaitpref.language.base import (Candidate, ProposeMixin, Proposal, check_description,
                                    check_n)
from gaitpref.language.cache import RecordStore
from gaitpref.language.config import LanguageConfig
from gaitpref.language.errors import (LLMAuthError, LLMConnectionError, LLMError,
                                      LLMRefusalError, LLMResponseError, LLMTimeoutError)
from gaitpref.language.library import Library, load_library
from gaitpref.language.parse import InvalidAnswer, Refusal, one_line, parse_candidates, parse_ranking
from gaitpref.language.summaries import parse_summaries
from gaitpref.task.omega import Omega

T = TypeVar("T")
MISSING_KEY = "not-set"  # local servers ignore the key; OpenAI answers 401, reported clearly


@dataclass(frozen=True)
class ChatReply:
    content: str | None
    refusal: str | None = None
    finish_reason: str | None = None
    cached: bool = False


class ChatClient:
    """One chat-completions endpoint. The record/replay key is the whole request: base URL
    (a model name means different weights on different servers), model, messages,
    temperature and seed. Only answers are recorded, never errors, so a failed exchange is
    retried on the next run."""

    def __init__(self, config: LanguageConfig, store: RecordStore | None = None,
                 backoff_s: float = 0.5) -> None:
        self.config = config
        self.base_url = config.base_url.rstrip("/")
        self.store = store if store is not None else (RecordStore() if cache_enabled(config) else None)
        self.backoff_s = backoff_s
        self.requests_sent = 0  # HTTP requests actually sent (tests check replay sends none)
        self._client = None

    def _openai(self):
        if self._client is None:
            import openai

            key = os.environ.get(self.config.api_key_env, "").strip() or MISSING_KEY
            self._client = openai.OpenAI(api_key=key, base_url=self.base_url,
                                         timeout=self.config.timeout_s, max_retries=0)
        return self._client

    def request(self, messages: Sequence[dict], seed: int) -> dict:
        return {"base_url": self.base_url, "model": self.config.model,
                "messages": [dict(m) for m in messages],
                "temperature": self.config.temperature, "seed": int(seed)}

    def complete(self, messages: Sequence[dict], seed: int = 0) -> ChatReply:
        req = self.request(messages, seed)
        if self.store is not None:
            hit = self.store.get(req)
            if hit is not None:
                return ChatReply(hit.get("content"), hit.get("refusal"), hit.get("finish_reason"),
                                 cached=True)
        reply = self._send(req)
        if self.store is not None:
            self.store.put(req, {"content": reply.content, "refusal": reply.refusal,
                                 "finish_reason": reply.finish_reason})
        return reply

    def _send(self, req: dict) -> ChatReply:
        import openai

        client = self._openai()
        tries = 1 + self.config.max_retries
        where = self.base_url
        last: Exception | None = None
        for attempt in range(tries):
            if attempt:
                time.sleep(min(self.backoff_s * 2 ** (attempt - 1), 8.0))
            self.requests_sent += 1
            try:
                resp = client.chat.completions.create(
                    model=req["model"], messages=req["messages"],
                    temperature=req["temperature"], seed=req["seed"])
            except (openai.AuthenticationError, openai.PermissionDeniedError) as exc:
                hint = (f"${self.config.api_key_env} is not set"
                        if not os.environ.get(self.config.api_key_env) else
                        f"check ${self.config.api_key_env}")
                raise LLMAuthError(f"{where} rejected the API key (HTTP {exc.status_code}); "
                                   f"{hint}") from None
            except openai.NotFoundError:
                raise LLMError(f"{where}: model {req['model']!r} or the chat-completions "
                               "endpoint was not found (HTTP 404)") from None
            except (openai.RateLimitError, openai.InternalServerError) as exc:
                last = exc
                continue
            except openai.APIStatusError as exc:
                raise LLMError(f"{where} refused the request (HTTP {exc.status_code}): "
                               f"{one_line(exc.message, 160)}") from None
            except openai.APITimeoutError as exc:  # before APIConnectionError: a subclass
                last = exc
                continue
            except openai.APIConnectionError as exc:
                last = exc
                continue
            except openai.OpenAIError as exc:  # e.g. a response that is not chat-completions
                raise LLMError(f"{where} gave an unusable response: {one_line(exc, 160)}") from None
            if not resp.choices:
                return ChatReply(None, None, None)
            choice = resp.choices[0]
            msg = choice.message
            return ChatReply(msg.content, getattr(msg, "refusal", None), choice.finish_reason)
        if isinstance(last, openai.APITimeoutError):
            raise LLMTimeoutError(f"no answer from {where} within {self.config.timeout_s:g} s "
                                  f"({tries} tries)")
        if isinstance(last, openai.APIConnectionError):
            raise LLMConnectionError(f"cannot reach the LLM server at {where} ({tries} tries)")
        status = getattr(last, "status_code", "?")
        raise LLMError(f"the LLM server at {where} kept failing (HTTP {status}, {tries} tries)")


def cache_enabled(config: LanguageConfig) -> bool:
    # The env var wins even over a config that says on: it is the quick way to turn it off.
    env = os.environ.get("GAITPREF_LLM_CACHE", "").strip().lower()
    return config.cache and env not in {"off", "0", "false", "no"}


class LLMGenerator(ProposeMixin):
    name = "openai"

    def __init__(self, config: LanguageConfig | None = None, *, library: Library | None = None,
                 embedder=None, client: ChatClient | None = None, backoff_s: float = 0.5) -> None:
        self.config = config or LanguageConfig(backend="openai")
        self.library = library or load_library()
        self._embedder = embedder
        self.client = client or ChatClient(self.config, backoff_s=backoff_s)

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
        """Send; on an unusable answer, re-ask with the error, up to max_retries times."""
        messages = list(messages)
        tries = 1 + self.config.max_retries
        last: InvalidAnswer | None = None
        for _ in range(tries):
            reply = self.client.complete(messages, seed)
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
