"""The LLM backend against a real chat-completions server on loopback, scripted per test."""

from __future__ import annotations

import json
import time

import openai  # noqa: F401 (loaded up front: the deadline tests time the server, not the import)
import pytest
from language_helpers import FOUR, Reply, candidates_json

from gaitpref.language.cache import RecordStore
from gaitpref.language.config import LanguageConfig
from gaitpref.language.errors import (LLMAuthError, LLMConnectionError, LLMError,
                                      LLMRefusalError, LLMResponseError, LLMTimeoutError)
from gaitpref.language import llm
from gaitpref.language.llm import ChatClient, LLMGenerator
from gaitpref.task.omega import Omega

VALID = candidates_json(FOUR)


def make(server, tmp_path, *, cache=False, embedder=None, **cfg) -> LLMGenerator:
    cfg.setdefault("max_retries", 2)
    cfg.setdefault("timeout_s", 5.0)
    config = LanguageConfig(backend="openai", base_url=server.base_url, model="test-model",
                            api_key_env="GAITPREF_TEST_KEY", cache=cache,
                            examples="similar" if embedder else "fixed", **cfg)
    store = RecordStore(tmp_path / "llm") if cache else None
    client = ChatClient(config, store=store)
    return LLMGenerator(config, client=client, embedder=embedder)


def assert_four(omegas):
    assert omegas == [Omega.make(v, p, g) for v, p, g in FOUR]


def test_valid_json_and_the_prompt_follows_the_paper(chat_server, tmp_path, embedder, monkeypatch):
    monkeypatch.setenv("GAITPREF_TEST_KEY", "sk-test")
    chat_server.queue(Reply(VALID))
    gen = make(chat_server, tmp_path, embedder=embedder, temperature=0.3)
    prop = gen.propose_detailed("a nervous dog unsure whether to come closer", 4, seed=11)
    assert_four(prop.omegas)
    assert prop.reasoning.startswith("step by step")
    (req,) = chat_server.requests
    assert req["path"] == "/v1/chat/completions" and req["auth"] == "Bearer sk-test"
    body = req["body"]
    assert (body["model"], body["temperature"], body["seed"]) == ("test-model", 0.3, 11)
    system, user = body["messages"][0]["content"], body["messages"][1]["content"]
    assert "-0.5" in system and "nose up" in system and "pace" in system  # meaning and range
    assert "Examples of descriptions" in user and "exactly 4" in user
    assert "cover its plausible interpretations" in user and "step by step" in user
    # in-context examples come from the library, the most similar ones
    assert "a shy dog keeping its distance" in user
    for task in ("\"a happy dog\" ->", "\"a scared dog\" ->"):
        assert task not in user


@pytest.mark.parametrize("content", [
    "Let me think. A nervous dog hesitates.\n\n" + VALID + "\n",
    "Reasoning: it backs off.\n```json\n" + VALID + "\n```\nHope this helps!",
    "```\n" + VALID + "\n```",
])
def test_json_in_prose_or_a_code_fence(chat_server, tmp_path, content):
    chat_server.queue(Reply(content))
    assert_four(make(chat_server, tmp_path).propose("a nervous dog", 4))
    assert len(chat_server.requests) == 1


def test_json_without_reasoning_field_takes_the_prose(chat_server, tmp_path):
    body = json.dumps({"candidates": [{"velocity": v, "pitch": p, "gait": g} for v, p, g in FOUR]})
    chat_server.queue(Reply("It would back away, head low.\n" + body))
    prop = make(chat_server, tmp_path).propose_detailed("a nervous dog", 4)
    assert prop.reasoning == "It would back away, head low."


@pytest.mark.parametrize("bad,error", [
    ('{"reasoning": "x", "candidates": [{"velocity": 0.1, "pitch": 0, "gait": "trot",}]}',
     "not valid JSON"),
    (candidates_json([(0.8, 0.0, "trot"), *FOUR[1:]]), "velocity 0.8 is outside"),
    (candidates_json([(0.1, -0.45, "trot"), *FOUR[1:]]), "pitch -0.45 is outside"),
    # a bound beyond what the bound holds (gaitpref.task.envelope): re-asked with the reason
    (candidates_json([(0.45, 0.0, "bound"), *FOUR[1:]]), "a bound holds |velocity| <= 0.25 m/s"),
    (candidates_json(FOUR[:2]), "expected 4 candidates, got 2"),
    (candidates_json([FOUR[0], FOUR[0], *FOUR[2:]]), "repeats candidate 1"),
    (candidates_json([(0.1, 0.0, "gallop"), *FOUR[1:]]), "gait must be one of"),
    ('{"candidates": [' + ', '.join(['{"velocity": "fast", "pitch": 0, "gait": "trot"}'] * 4)
     + ']}', "must be a number"),
    ('{"candidates": [{"velocity": NaN, "pitch": 0, "gait": "trot"}]}', "not valid JSON"),
    ('{"answer": 1}', 'no "candidates" field'),
    ("I think it should trot backwards slowly.", "no JSON object"),
])
def test_invalid_answer_is_reasked_with_the_error(chat_server, tmp_path, bad, error):
    chat_server.queue(Reply(bad), Reply(VALID))
    assert_four(make(chat_server, tmp_path).propose("a nervous dog", 4))
    second = chat_server.requests[1]["body"]["messages"]
    assert second[-2] == {"role": "assistant", "content": bad}
    assert error in second[-1]["content"]


@pytest.mark.parametrize("bad,error", [
    ("not json at all {", "no JSON object"),
    (candidates_json([(0.8, 0.0, "trot"), *FOUR[1:]]), "outside"),
    (candidates_json(FOUR[:3]), "expected 4 candidates, got 3"),
])
def test_invalid_every_time_ends_in_one_clear_error(chat_server, tmp_path, bad, error):
    chat_server.queue(*[Reply(bad)] * 3)
    with pytest.raises(LLMResponseError) as exc:
        make(chat_server, tmp_path, max_retries=2).propose("a nervous dog", 4)
    msg = str(exc.value)
    assert "\n" not in msg and error in msg and "3 tries" in msg
    assert len(chat_server.requests) == 3


def test_slow_answer_past_the_deadline(chat_server, tmp_path):
    chat_server.queue(Reply(VALID, delay=1.0), Reply(VALID, delay=1.0))
    start = time.monotonic()
    with pytest.raises(LLMTimeoutError, match=r"no answer from .* \(model 'test-model'\) within 0.3 s"):
        make(chat_server, tmp_path, timeout_s=0.3, max_retries=1).propose("a dog", 4)
    assert time.monotonic() - start < 0.8


def test_a_server_that_never_answers_ends_at_the_deadline(hung_server, tmp_path):
    notices = []
    config = LanguageConfig(backend="openai", base_url=hung_server, model="slow-model",
                            cache=False, examples="fixed", timeout_s=1.5, max_retries=2)
    gen = LLMGenerator(config, client=ChatClient(config, notice=notices.append))
    start = time.monotonic()
    with pytest.raises(LLMTimeoutError, match=r"within 1.5 s"):
        gen.propose("a dog", 4)
    assert 1.4 < time.monotonic() - start < 2.0
    assert notices == []  # shorter than NOTICE_AFTER_S: nothing said before the error


def test_a_long_wait_says_what_it_waits_for(hung_server, tmp_path, monkeypatch):
    monkeypatch.setattr(llm, "NOTICE_AFTER_S", 0.2)
    notices = []
    config = LanguageConfig(backend="openai", base_url=hung_server, model="slow-model",
                            cache=False, examples="fixed", timeout_s=1.5, max_retries=0)
    gen = LLMGenerator(config, client=ChatClient(config, notice=notices.append))
    with pytest.raises(LLMTimeoutError):
        gen.propose("a dog", 4)
    assert notices == [f"gaitpref: waiting for model 'slow-model' at {hung_server} "
                       "(gives up after 1.5 s: timeout_s)"]


def test_reasks_share_one_deadline(chat_server, tmp_path):
    # each answer is invalid and takes 0.6 s: the second ask is cut at the 1 s deadline,
    # where one timeout per try would have let three tries run for 1.8 s
    chat_server.queue(*[Reply("not json", delay=0.6)] * 3)
    start = time.monotonic()
    with pytest.raises(LLMTimeoutError, match=r"within 1 s"):
        make(chat_server, tmp_path, timeout_s=1.0, max_retries=2).propose("a dog", 4)
    assert time.monotonic() - start < 1.4
    assert len(chat_server.requests) == 2


def test_http_500_then_success(chat_server, tmp_path):
    chat_server.queue(Reply(status=500, content="overloaded"), Reply(VALID))
    gen = make(chat_server, tmp_path)
    assert_four(gen.propose("a dog", 4))
    # the openai client's own retry (max_retries): one call from here, two HTTP requests
    assert gen.client.requests_sent == 1 and len(chat_server.requests) == 2


def test_http_500_every_time(chat_server, tmp_path):
    chat_server.queue(*[Reply(status=503)] * 3)
    with pytest.raises(LLMError, match=r"kept failing \(HTTP 503, 3 tries\)"):
        make(chat_server, tmp_path).propose("a dog", 4)


def test_401_fails_at_once_with_a_clear_error(chat_server, tmp_path, monkeypatch):
    monkeypatch.delenv("GAITPREF_TEST_KEY", raising=False)
    chat_server.queue(Reply(status=401, content="Invalid API key"), Reply(VALID))
    with pytest.raises(LLMAuthError, match=r"rejected the API key \(HTTP 401\); "
                                           r"\$GAITPREF_TEST_KEY is not set"):
        make(chat_server, tmp_path).propose("a dog", 4)
    assert len(chat_server.requests) == 1


def test_refusals(chat_server, tmp_path):
    chat_server.queue(Reply(None, refusal="I can't help with that."), Reply(VALID))
    assert_four(make(chat_server, tmp_path).propose("a dog", 4))
    chat_server.queue(*[Reply("I'm sorry, but I can't assist with robot control.")] * 2)
    with pytest.raises(LLMRefusalError, match="declined"):
        make(chat_server, tmp_path, max_retries=1).propose("a dog", 4)


def test_connection_refused(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    config = LanguageConfig(backend="openai", base_url=f"http://127.0.0.1:{port}/v1",
                            cache=False, max_retries=1, examples="fixed")
    gen = LLMGenerator(config, client=ChatClient(config))
    with pytest.raises(LLMConnectionError, match=r"cannot reach .* \(2 tries\)"):
        gen.propose("a dog", 4)


def test_record_and_replay(chat_server, tmp_path, monkeypatch):
    chat_server.queue(Reply("oops"), Reply(VALID))
    first = make(chat_server, tmp_path, cache=True).propose("a sleepy dog", 4, seed=3)
    assert len(chat_server.requests) == 2
    replay = make(chat_server, tmp_path, cache=True)
    assert replay.propose("a sleepy dog", 4, seed=3) == first  # the invalid turn replays too
    assert len(chat_server.requests) == 2 and replay.client.requests_sent == 0
    # a different seed is a different request
    chat_server.queue(Reply(VALID))
    make(chat_server, tmp_path, cache=True).propose("a sleepy dog", 4, seed=4)
    assert len(chat_server.requests) == 3
    # GAITPREF_LLM_CACHE=off: neither replayed nor recorded
    monkeypatch.setenv("GAITPREF_LLM_CACHE", "off")
    chat_server.queue(Reply(VALID))
    config = LanguageConfig(backend="openai", base_url=chat_server.base_url, model="test-model",
                            api_key_env="GAITPREF_TEST_KEY", examples="fixed", cache=True)
    gen = LLMGenerator(config, client=ChatClient(config))
    assert gen.client.store is None
    gen.propose("a sleepy dog", 4, seed=3)
    assert len(chat_server.requests) == 4


def test_best_guess_revise_and_rank(chat_server, tmp_path):
    gen = make(chat_server, tmp_path)
    chat_server.queue(Reply(candidates_json([(0.15, 0.15, "bound")])))
    assert gen.best_guess("a joyful dog") == Omega.make(0.15, 0.15, "bound")
    chat_server.queue(Reply(candidates_json([(0.25, 0.15, "bound")])))
    assert gen.revise("a joyful dog", Omega.make(0.15, 0.15, "bound"), "faster") \
        == Omega.make(0.25, 0.15, "bound")
    revise_prompt = chat_server.requests[-1]["body"]["messages"][1]["content"]
    assert '"faster"' in revise_prompt and '"velocity": 0.15' in revise_prompt

    summaries = [{"omega": Omega.make(v, 0.0, "trot").to_list(), "mean_velocity": v,
                  "mean_pitch": 0.0, "fell": False, "return": 1.0,
                  "gait_match": {"trot": 0.9, "pace": 0.5, "bound": 0.4}} for v in (0.1, 0.4, -0.2)]
    chat_server.queue(Reply('{"reasoning": "x", "ranking": [0, 1]}'),
                      Reply('Thinking...\n{"reasoning": "fastest first", "ranking": [1, 0, 2]}'))
    assert gen.rank("a joyful dog", summaries) == [1, 0, 2]
    rank_req = chat_server.requests[-1]["body"]["messages"]
    assert '"mean_velocity": 0.4' in rank_req[1]["content"]
    assert "each id 0..2 exactly once" in rank_req[-1]["content"]


def test_model_output_is_never_executed(chat_server, tmp_path):
    evil = ('{"reasoning": "__import__(\'os\').system(\'touch PWNED\')", "candidates": ['
            '{"velocity": "__import__(\'os\').getpid()", "pitch": 0, "gait": "trot"}]}')
    chat_server.queue(*[Reply(evil)] * 2)
    with pytest.raises(LLMResponseError, match="must be a number"):
        make(chat_server, tmp_path, max_retries=1).propose("a dog", 1)
    assert not (tmp_path / "PWNED").exists()


# issue 20: what a server hands back is data; credentials never leave it -----------------------
KEY = "sk-test-0123456789abcdefSECRET"


@pytest.mark.parametrize("raw,ctype", [
    (b"<html><body>502 Bad Gateway</body></html>", "text/html"),
    (b"not json at all", "application/json"),
    (b'[1, 2, 3]', "application/json"),
    (b'{"choices": "none"}', "application/json"),
    (b'{"choices": [{"message": "hello"}]}', "application/json"),
    (b'{"choices": [{"message": {"content": 5}, "finish_reason": "stop"}]}', "application/json"),
], ids=["html", "text-as-json", "list", "choices-str", "message-str", "content-int"])
def test_an_answer_off_the_protocol_is_one_error_with_no_reask(chat_server, tmp_path, raw, ctype):
    chat_server.queue(Reply(raw=raw, content_type=ctype), Reply(VALID))
    with pytest.raises(LLMResponseError, match="did not answer in the chat-completions protocol"):
        make(chat_server, tmp_path, cache=True).propose("a dog", 4)
    assert len(chat_server.requests) == 1  # the protocol broken: not the model's to fix by a re-ask
    assert not list((tmp_path / "llm").rglob("*.json"))  # nothing recorded


def test_the_cli_says_an_answer_off_the_protocol_in_one_line(chat_server, capsys):
    from gaitpref.cli.main import main

    chat_server.queue(Reply(raw=b"<html>oops</html>", content_type="text/html"))
    code = main(["candidates", "a dog", "--backend", "openai", "--base-url", chat_server.base_url,
                 "--no-cache", "--max-retries", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "chat-completions protocol" in err[0], err


def _leaks(text: str, secrets) -> list[str]:
    return [s for s in secrets if s in text]


def test_a_key_quoted_in_an_answer_reaches_no_reask_message_or_cache(chat_server, tmp_path,
                                                                       monkeypatch):
    monkeypatch.setenv("GAITPREF_TEST_KEY", KEY)
    quoted = json.dumps({"reasoning": f"my headers say Authorization: Bearer {KEY}",
                         "candidates": [{"velocity": f"Bearer {KEY}", "pitch": 0, "gait": "trot"}]})
    chat_server.queue(Reply(quoted), Reply(f"the key is {KEY}, i.e. {KEY[:14]}"))
    with pytest.raises(LLMResponseError) as info:
        make(chat_server, tmp_path, cache=True, max_retries=1).propose("a dog", 1)
    reask = json.dumps(chat_server.requests[1]["body"]["messages"][2:])
    assert "must be a number" in reask and "Bearer ***" in reask
    cached = "".join(p.read_text() for p in (tmp_path / "llm").rglob("*.json"))
    assert cached and "***" in cached
    for text in (str(info.value), reask, cached):
        assert not _leaks(text, [KEY, KEY[:14]]), text


def test_basic_credentials_from_the_url_are_sent_as_basic_and_never_shown(chat_server, tmp_path):
    import base64

    user, password = "pupper", "hunter2pass"
    basic = base64.b64encode(f"{user}:{password}".encode()).decode()
    url = chat_server.base_url.replace("http://", f"http://{user}:{password}@")
    config = LanguageConfig(backend="openai", base_url=url, model="test-model", cache=True,
                            api_key_env="GAITPREF_TEST_KEY", max_retries=1, examples="fixed")
    store = RecordStore(tmp_path / "llm")
    gen = LLMGenerator(config, client=ChatClient(config, store=store))
    echo = json.dumps({"candidates": [{"velocity": f"Basic {basic}", "pitch": 0, "gait": "trot"}],
                       "reasoning": f"{user}:{password} sent {basic}; pw {password}"})
    chat_server.queue(Reply(echo), Reply(f"{url} {basic}"))
    with pytest.raises(LLMResponseError) as info:
        gen.propose("a dog", 1)
    assert chat_server.requests[0]["auth"] == f"Basic {basic}"  # the right header, not lost
    reask = json.dumps(chat_server.requests[1]["body"]["messages"][2:])
    cached = "".join(p.read_text() for p in (tmp_path / "llm").rglob("*.json"))
    for text in (str(info.value), reask, cached):
        assert not _leaks(text, [basic, password, f"{user}:{password}"]), text


def test_a_url_with_credentials_and_a_key_is_refused(monkeypatch):
    from gaitpref.errors import ConfigError

    monkeypatch.setenv("GAITPREF_TEST_KEY", KEY)
    config = LanguageConfig(backend="openai", base_url="http://me:secretpw@127.0.0.1:9/v1",
                            api_key_env="GAITPREF_TEST_KEY", cache=False)
    with pytest.raises(ConfigError, match="one Authorization header") as info:
        ChatClient(config)
    assert "secretpw" not in str(info.value) and KEY not in str(info.value)
