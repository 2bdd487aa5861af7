"""`gaitpref candidates`: in a fresh process and in-process; errors are one line, exit 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import socket
import time

import pytest
from language_helpers import FOUR, Reply, candidates_json

from gaitpref.cli.main import main
from gaitpref.task.omega import Omega


def gaitpref(*args: str, cache_dir, **env: str) -> subprocess.CompletedProcess:
    full_env = {**os.environ, "GAITPREF_CACHE_DIR": str(cache_dir), "HF_HUB_OFFLINE": "1", **env}
    return subprocess.run([sys.executable, "-m", "gaitpref.cli.main", "candidates", *args],
                          capture_output=True, text=True, env=full_env, timeout=120)


def assert_one_line_error(stderr: str, needle: str) -> None:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("gaitpref candidates: error: ") and needle in lines[0]
    assert "Traceback" not in stderr


def test_cold_process_offline_json(cache_dir):
    out = gaitpref("a happy dog", "-n", "4", "--backend", "offline", "--json", cache_dir=cache_dir)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["description"] == "a happy dog" and doc["backend"] == "offline"
    omegas = [Omega.from_sequence(c["omega"]) for c in doc["candidates"]]
    assert len(omegas) == 4 and len(set(omegas)) == 4
    assert all(c["gait"] == o.gait and c["rationale"] and c["source"]
               for c, o in zip(doc["candidates"], omegas))
    assert "reasoning" not in doc


def test_llm_backend_json(cache_dir, chat_server, capsys):
    chat_server.queue(Reply("Thinking about it.\n```json\n" + candidates_json(FOUR) + "\n```"))
    assert main(["candidates", "a scared dog", "-n", "4", "--backend", "openai", "--base-url",
                 chat_server.base_url, "--model", "m1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["backend"] == "openai" and doc["reasoning"]
    assert [c["omega"] for c in doc["candidates"]] == [Omega.make(*c).to_list() for c in FOUR]
    assert all(c["source"] == "llm" for c in doc["candidates"])


def test_401_in_a_fresh_process_is_one_line(cache_dir, chat_server):
    chat_server.queue(Reply(status=401, content="bad key"))
    out = gaitpref("a scared dog", "--backend", "openai", "--base-url", chat_server.base_url,
                   cache_dir=cache_dir, GAITPREF_LLM_API_KEY_ENV="NO_SUCH_KEY_VAR")
    assert out.returncode == 2
    assert_one_line_error(out.stderr, "$NO_SUCH_KEY_VAR is not set")
    assert out.stdout == ""


def test_text_output_shows_reasoning(cache_dir, chat_server, capsys):
    chat_server.queue(Reply(candidates_json(FOUR, reasoning="It backs away with its head low.")))
    rc = main(["candidates", "a scared dog", "--backend", "openai", "--base-url",
               chat_server.base_url, "--no-cache"])
    out = capsys.readouterr().out
    assert rc == 0 and "4 candidates" in out and "reasoning: It backs away" in out


@pytest.mark.parametrize("replies,flags,needle", [
    ([Reply("not json")] * 2, ["--max-retries", "1"], "no valid answer in 2 tries"),
    ([Reply(candidates_json([(0.9, 0, "trot")] + FOUR[1:]))] * 2, ["--max-retries", "1"],
     "velocity 0.9 is outside"),
    ([Reply(candidates_json(FOUR[:1]))] * 2, ["--max-retries", "1"], "expected 4 candidates"),
    ([Reply(candidates_json(FOUR), delay=1.0)], ["--max-retries", "0", "--timeout", "0.3"],
     "no answer from"),
    ([Reply(status=500)], ["--max-retries", "0"], "kept failing (HTTP 500"),
])
def test_llm_failures_are_one_line_with_exit_2(cache_dir, chat_server, capsys, replies, flags,
                                               needle):
    chat_server.queue(*replies)
    rc = main(["candidates", "a dog", "--backend", "openai", "--base-url", chat_server.base_url,
               "--no-cache", *flags])
    err = capsys.readouterr().err
    assert rc == 2
    assert_one_line_error(err, needle)


def test_cache_flag_and_config_file(cache_dir, chat_server, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "gaitpref.toml").write_text(
        f'[language]\nbackend = "openai"\nbase_url = "{chat_server.base_url}"\n'
        'model = "from-file"\nmax_retries = 0\n')
    chat_server.queue(Reply(candidates_json(FOUR)))
    assert main(["candidates", "a tired dog", "--json"]) == 0
    assert chat_server.requests[-1]["body"]["model"] == "from-file"
    assert main(["candidates", "a tired dog", "--json"]) == 0  # replayed from the cache
    assert len(chat_server.requests) == 1
    assert list((cache_dir / "llm").rglob("*.json"))
    chat_server.queue(Reply(candidates_json(FOUR)))
    assert main(["candidates", "a tired dog", "--json", "--no-cache"]) == 0
    assert len(chat_server.requests) == 2
    assert capsys.readouterr().out.count('"backend": "openai"') == 3


def test_bad_arguments(cache_dir, capsys):
    assert main(["candidates", "a dog", "-n", "0"]) == 2
    assert_one_line_error(capsys.readouterr().err, "n must be")
    assert main(["candidates", "  ", "--backend", "random"]) == 2
    assert_one_line_error(capsys.readouterr().err, "description is empty")
    assert main(["candidates", "a dog", "--backend", "openai", "--base-url", "localhost"]) == 2
    assert_one_line_error(capsys.readouterr().err, "base_url")
    assert main(["candidates", "a dog", "--backend", "random", "-n", "3", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["candidates"]) == 3


def test_a_server_that_never_answers_ends_at_the_deadline(cache_dir, hung_server, tmp_path):
    (tmp_path / "gaitpref.toml").write_text('[language]\nexamples = "fixed"\n')
    start = time.monotonic()
    out = gaitpref("a dog", "--backend", "openai", "--base-url", hung_server, "--model", "m1",
                   "--config", str(tmp_path / "gaitpref.toml"), cache_dir=cache_dir,
                   GAITPREF_LLM_TIMEOUT_S="6", GAITPREF_LLM_CACHE="off")
    elapsed = time.monotonic() - start
    assert out.returncode == 2 and elapsed < 6 + 4, (elapsed, out.stderr)  # 4 s: start-up
    waiting, error = out.stderr.strip().splitlines()
    assert waiting == f"gaitpref: waiting for model 'm1' at {hung_server} (gives up after 6 s: timeout_s)"
    assert error == (f"gaitpref candidates: error: no answer from {hung_server} (model 'm1') "
                     "within 6 s (timeout_s)")
    assert out.stdout == ""


def test_the_default_deadline_is_short():
    from gaitpref.language.config import LanguageConfig

    assert LanguageConfig().timeout_s <= 30


SECRET_KEY = "sk-live-0123456789abcdefSECRET"


@pytest.mark.parametrize("base_url_userinfo", ["", "alice:hunter2-pw@"])
def test_an_echoed_api_key_or_url_password_never_reaches_the_error(cache_dir, chat_server,
                                                                   base_url_userinfo):
    chat_server.queue(Reply(status=400, content="unsupported parameter", echo_auth=True))
    url = chat_server.base_url.replace("http://", "http://" + base_url_userinfo)
    # a URL's user:password is sent as Basic only where no key is set (both at once: refused)
    out = gaitpref("a dog", "--backend", "openai", "--base-url", url, "--no-cache",
                   cache_dir=cache_dir, OPENAI_API_KEY="" if base_url_userinfo else SECRET_KEY)
    assert chat_server.requests  # the server did see (and echo) the key
    assert out.returncode == 2
    assert_one_line_error(out.stderr, "refused the request (HTTP 400)")
    assert "unsupported parameter" in out.stderr
    assert "SECRET" not in out.stderr and "hunter2" not in out.stderr
    assert "Authorization: Bearer ***" in out.stderr or "Authorization: Basic ***" in out.stderr
    if base_url_userinfo:
        assert "http://***@127.0.0.1" in out.stderr
        assert chat_server.requests[0]["auth"].startswith("Basic ")


def test_a_url_password_beside_a_key_is_refused_before_any_request(cache_dir, chat_server):
    url = chat_server.base_url.replace("http://", "http://alice:hunter2-pw@")
    out = gaitpref("a dog", "--backend", "openai", "--base-url", url, "--no-cache",
                   cache_dir=cache_dir, OPENAI_API_KEY=SECRET_KEY)
    assert out.returncode == 2 and not chat_server.requests
    assert_one_line_error(out.stderr, "one Authorization header")
    assert "hunter2" not in out.stderr and "SECRET" not in out.stderr


def test_url_credentials_are_not_stored_in_the_cache_nor_printed(cache_dir, chat_server):
    chat_server.queue(Reply(candidates_json(FOUR)))
    url = chat_server.base_url.replace("http://", "http://alice:hunter2-pw@")
    out = gaitpref("a dog", "--backend", "openai", "--base-url", url, "--json", cache_dir=cache_dir)
    assert out.returncode == 0, out.stderr
    (entry,) = (cache_dir / "llm").rglob("*.json")
    text = entry.read_text()
    assert "hunter2" not in text
    assert json.loads(text)["request"]["base_url"] == chat_server.base_url.replace(
        "http://", "http://***@")
    # unreachable: the message names the server without its password
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = gaitpref("a dog", "--backend", "openai", "--max-retries", "0", "--no-cache",
                   "--base-url", f"http://alice:hunter2-pw@127.0.0.1:{port}/v1", cache_dir=cache_dir)
    assert out.returncode == 2 and "hunter2" not in out.stderr
    assert_one_line_error(out.stderr, f"cannot reach the LLM server at http://***@127.0.0.1:{port}/v1")
