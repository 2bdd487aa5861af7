"""End to end in a real browser: Playwright driving Debian's Chromium, headless, against the
real server. Types a description, reorders the candidates (keyboard, drag, a tie), learns,
checks the learned behaviour plays, saves it, and reloads the session."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        # WebGL in software (SwiftShader): there is no GPU here
        "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]
SCREENSHOT_COPY = Path("/tmp/gaitpref-e2e.png")


@pytest.fixture()
def page(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is installed by scripts/install")
    if not Path(CHROMIUM).exists():
        pytest.skip("Debian's chromium is installed by scripts/install")
    with sync_api.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=CHROMIUM, headless=True, args=ARGS,
            viewport={"width": 1280, "height": 900}, chromium_sandbox=False)
        pg = context.new_page()
        errors: list[str] = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.errors = errors
        try:
            yield pg
        finally:
            context.close()


def drawn(page, selector) -> int:
    return int(page.locator(selector).get_attribute("data-drawn") or 0)


def card_labels(page) -> list[str]:
    return page.locator("#cards .card .label").all_inner_texts()


def test_describe_rank_learn_save_reload(page, server, client, tmp_path):
    import time
    t0 = time.monotonic()
    lap = lambda what: print(f"{what}: {time.monotonic() - t0:.1f} s", flush=True)  # noqa: E731 (-s)
    page.goto(server.url + "/")
    page.fill("#description", "a proud and bouncy dog")
    assert page.input_value("#n") == "4"
    page.click("#propose")
    page.wait_for_selector("#cards[data-ready='1']", timeout=90_000)
    assert card_labels(page) == ["A", "B", "C", "D"]
    lap("candidates playing")

    # every candidate is playing: each canvas keeps being redrawn
    first = [drawn(page, f"#cards .card:nth-child({i}) canvas") for i in range(1, 5)]
    page.wait_for_timeout(800)
    later = [drawn(page, f"#cards .card:nth-child({i}) canvas") for i in range(1, 5)]
    assert all(b > a for a, b in zip(first, later)), (first, later)

    # keyboard: C up twice -> C A B D
    page.focus("#cards .card[data-id] >> nth=2")
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowLeft")
    assert card_labels(page) == ["C", "A", "B", "D"]
    # a button: B down -> C A D B
    page.click("#cards .card:nth-child(3) button.down")
    assert card_labels(page) == ["C", "A", "D", "B"]
    # drag: B onto the left half of A -> C B A D
    target = page.locator("#cards .card:nth-child(2) .card-head")
    box = target.bounding_box()
    page.locator("#cards .card:nth-child(4) .card-head").drag_to(
        target, target_position={"x": 4, "y": box["height"] / 2})
    assert card_labels(page) == ["C", "B", "A", "D"]
    # a tie: A ties with B
    page.check("#cards .card:nth-child(3) input.tie")
    assert page.inner_text("#ranking-text") == "Ranking: C > B = A > D"

    page.click("#learn")
    page.wait_for_selector("#learned-status[data-state='playing']", timeout=60_000)
    before = drawn(page, "#learned-canvas")
    page.wait_for_timeout(800)
    assert drawn(page, "#learned-canvas") > before  # animating
    lap("learned behaviour playing")
    assert page.inner_text("#learned-words").startswith("It learned:")
    assert "±" in page.inner_text("#learned-uncertainty") or "not pinned" in page.inner_text("#learned-uncertainty")

    # the server got exactly that ranking
    sid = page.evaluate("location.hash").split("session=")[1]
    history = client.get(f"/api/sessions/{sid}").json()
    cands = {c["label"]: c["id"] for c in history["rounds"][0]["candidates"]}
    assert history["rounds"][0]["ranking"] == [[cands["C"]], [cands["B"], cands["A"]], [cands["D"]]]
    assert history["result"] is not None

    page.fill("#save-name", "proud bounce")
    page.click("#save")
    page.wait_for_selector("#behaviours li.item:has-text('proud bounce')", timeout=30_000)
    page.click("#behaviours li.item:has-text('proud bounce') button")
    page.wait_for_function("Number(document.querySelector('#library-canvas').dataset.drawn || 0) > 2",
                           timeout=30_000)
    page.evaluate("document.querySelector('#learned').scrollIntoView()")
    page.wait_for_timeout(300)

    shot = tmp_path / "gaitpref-e2e.png"
    page.screenshot(path=str(shot), full_page=True)
    shutil.copyfile(shot, SCREENSHOT_COPY)
    lap("saved and screenshot taken")
    assert shot.stat().st_size > 20_000

    # reload: the session comes back from the server, ranking and learned behaviour included
    page.reload()
    page.wait_for_selector("#cards[data-ready='1']", timeout=60_000)
    assert card_labels(page) == ["C", "B", "A", "D"]
    page.wait_for_selector("#learned-status[data-state='playing']", timeout=30_000)
    assert not page.errors, page.errors


def test_study_page_runs_a_trial(page, server):
    """The study page end to end: both blinded sets ranked, feedback given, finals rated."""
    import sqlite3

    page.goto(server.url + "/study")
    page.wait_for_function("document.querySelector('#title').textContent === 'Test study'")
    page.fill("#participant", "browser-participant")
    assert page.input_value("#description") in ("a fearful dog", "a playful dog")
    page.click("#begin")
    page.wait_for_selector("#rank:not([hidden])", timeout=90_000)
    page.wait_for_selector("#progress[hidden]", state="attached", timeout=90_000)
    assert page.locator("#sets ol.cards").count() == 2
    page.click("#submit-rankings")
    page.wait_for_selector("#feedback:not([hidden])", timeout=60_000)
    page.fill("#feedback-text", "a bit faster and head up")
    page.click("#feedback-form button[type=submit]")
    page.wait_for_selector("#rate:not([hidden])", timeout=60_000)
    for label, value in zip("1234", "7531"):
        page.check(f"input[name='rate-{label}'][value='{value}']")
    page.check("input[name='best'][value='1']")
    page.click("#rate-form button[type=submit]")
    page.wait_for_selector("#done:not([hidden])", timeout=30_000)
    assert page.locator("#error").is_hidden(), page.inner_text("#error")
    assert not page.errors, page.errors
    conn = sqlite3.connect(f"file:{server.data_dir / 'gaitpref.sqlite3'}?mode=ro", uri=True)
    try:
        row = conn.execute("SELECT ratings, best FROM study_trials WHERE participant = ? AND "
                           "completed IS NOT NULL", ("browser-participant",)).fetchone()
    finally:
        conn.close()
    assert row is not None and sorted(json.loads(row[0]).values()) == [1, 3, 5, 7]
