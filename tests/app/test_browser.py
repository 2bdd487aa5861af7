"""End to end in a real browser: Playwright driving Debian's Chromium, headless, against the
real server. The whole loop as a person goes through it: describe, wait (progress in sight,
animations playing), rank by keyboard, drag and a tie, learn (a confirmation first for an
untouched order), read the result (confidence, legend, details, robot commands), refine
(every card says how it differs from the last result), save (unique names), Back and Forward
over sessions and rounds, a failed request that hides nothing, reload, an axe-core scan, and
the phone layout."""

from __future__ import annotations

import json
import shutil
import threading
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        # WebGL in software (SwiftShader): there is no GPU here
        "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]
AXE = Path(__file__).parent / "axe" / "node_modules" / "axe-core" / "axe.min.js"
SHOTS = Path("/tmp/gaitpref-e2e")  # the screenshots, to look at


@pytest.fixture()
def page(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is installed by scripts/install")
    if not Path(CHROMIUM).exists():
        pytest.skip("Debian's chromium is installed by scripts/install --test")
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


def shot(page, name: str, full: bool = False) -> None:
    SHOTS.mkdir(exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"), full_page=full)


# Recorded in the page every 100 ms while it waits for the server (body[data-busy]): whether a
# progress element (a busy note beside a control, a panel's progress box) is fully on screen,
# whether the note of the control just pressed is, and a checksum of the learned viewer's
# pixels (so "the animation keeps playing" is about what is drawn, not a counter).
SAMPLER = """() => {
  window.__waits = [];
  const inView = e => { const r = e.getBoundingClientRect();
    return r.width > 0 && r.top >= 0 && r.bottom <= innerHeight && r.left >= 0 && r.right <= innerWidth; };
  const pixels = () => { const c = document.querySelector('#learned-canvas');
    if (!c || !c.width || c.closest('[hidden]')) return null;
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let h = 0; for (let i = 0; i < d.length; i += 97) h = (h * 31 + d[i]) >>> 0; return h; };
  let current = null;
  setInterval(() => {
    if (!document.body.dataset.busy) { current = null; return; }
    if (!current) { current = []; window.__waits.push(current); }
    const elements = [...document.querySelectorAll('.note.busy, .progress:not([hidden])')];
    current.push({ t: Math.round(performance.now()), any: elements.some(inView), notes: [...document.querySelectorAll('.note.busy')].map(e => [e.id, inView(e)]),
                   learned: pixels() });
  }, 100);
}"""


def waits(page) -> list[list[dict]]:
    return page.evaluate("window.__waits.splice(0)")


def check_waits(samples: list[list[dict]], note: str) -> list[dict]:
    """Every sample of every wait had progress on screen; the pressed control's note was on
    screen when the wait began."""
    assert samples, "no wait was seen"
    for wait in samples:
        assert all(s["any"] for s in wait), wait
        assert dict(wait[0]["notes"]).get(note) is True, wait[0]
    return [s for w in samples for s in w]


def test_the_whole_loop(page, server, client):
    import time
    t0 = time.monotonic()
    lap = lambda what: print(f"{what}: {time.monotonic() - t0:.1f} s", flush=True)  # noqa: E731 (-s)
    page.goto(server.url + "/")
    page.evaluate(SAMPLER)

    # an empty description: an error, which a valid edit clears
    page.click("#propose")
    assert "Say what behaviour" in page.inner_text("#describe-error")
    page.fill("#description", "a proud and bouncy dog")
    assert page.locator("#describe-error").is_hidden()
    assert page.inner_text("#char-count") == "22 / 500"
    page.click("#propose")
    page.wait_for_selector("#cards[data-playing='1']", timeout=90_000)  # the previews play
    page.wait_for_selector("#cards[data-ready='1']", timeout=90_000)
    check_waits(waits(page), "propose-note")
    assert card_labels(page) == ["A", "B", "C", "D"]
    first_session = page.evaluate("location.hash")
    lap("candidates playing")

    # every candidate is playing: each canvas keeps being redrawn
    counts = [drawn(page, f"#cards .card:nth-child({i}) canvas") for i in range(1, 5)]
    page.wait_for_timeout(800)
    assert all(b > a for a, b in zip(counts, [drawn(page, f"#cards .card:nth-child({i}) canvas")
                                             for i in range(1, 5)]))

    # Learn with the order untouched asks first
    page.click("#learn")
    assert page.locator("#learn-confirm").is_visible()
    assert page.evaluate("document.activeElement.id") == "learn-anyway"
    page.click("#learn-cancel")
    assert page.locator("#learn-confirm").is_hidden()

    # one tab stop per card: Tab goes from card to card, not through its buttons
    page.focus("#cards .card >> nth=0")
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.dataset.id") == page.locator("#cards .card >> nth=1").get_attribute("data-id")
    # keyboard: C up twice -> C A B D; a button: B down -> C A D B
    page.focus("#cards .card >> nth=2")
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowLeft")
    assert card_labels(page) == ["C", "A", "B", "D"]
    page.click("#cards .card:nth-child(3) button.down")
    assert card_labels(page) == ["C", "A", "D", "B"]
    # drag: B onto the left half of A -> C B A D; then A ties with B
    target = page.locator("#cards .card:nth-child(2) .card-head")
    box = target.bounding_box()
    page.locator("#cards .card:nth-child(4) .card-head").drag_to(
        target, target_position={"x": 4, "y": box["height"] / 2})
    assert card_labels(page) == ["C", "B", "A", "D"]
    page.check("#cards .card:nth-child(3) input.tie")
    assert page.inner_text("#ranking-text") == "Ranking: C > B = A > D"

    page.click("#learn")
    assert page.locator("#learn-confirm").is_hidden()  # it was reordered: no question
    page.wait_for_selector("#learned-canvas[data-partial]", timeout=60_000)
    assert page.evaluate("document.activeElement.id") == "learned-h"  # focus on the new panel
    page.wait_for_selector("#learned-canvas[data-partial='false']", timeout=60_000)
    page.wait_for_function("!document.body.dataset.busy", timeout=60_000)
    check_waits(waits(page), "learn-note")
    lap(f"learned behaviour playing ({page.evaluate('document.body.dataset.learnedPlayingMs')} ms "
        "from Learn to its first frames)")
    before = drawn(page, "#learned-canvas")
    page.wait_for_timeout(800)
    assert drawn(page, "#learned-canvas") > before  # animating
    assert page.inner_text("#learned-words").startswith("It learned:")
    summary = page.inner_text("#confidence-summary")
    assert "sure about" in summary and "the speed" in summary and "the head angle" in summary
    assert page.locator("#confidence dd .bar").count() == 3
    legend = page.locator("#confidence-legend")
    legend.scroll_into_view_if_needed()
    assert legend.is_visible() and "longer bar means it is surer" in legend.inner_text()
    # loss and weights behind "Details"; the robot's commands behind "Run on a Pupper v3"
    assert page.locator("#details-list").is_hidden()
    page.click("#learned-details summary")
    assert "Fit loss" in page.inner_text("#details-list")
    page.click("#robot summary")
    assert "/cmd_vel" in page.inner_text("#robot-shell") and "neural_controller_" in page.inner_text("#robot-shell")
    shot(page, "1-learned-1280", full=True)

    # the server got exactly that ranking
    sid = first_session.split("session=")[1].split("&")[0]
    history = client.get(f"/api/sessions/{sid}").json()
    cands = {c["label"]: c["id"] for c in history["rounds"][0]["candidates"]}
    assert history["rounds"][0]["ranking"] == [[cands["C"]], [cands["B"], cands["A"]], [cands["D"]]]

    # Refine while the server is busy with someone else's request: the wait is long enough to
    # watch, and the learned behaviour keeps playing through it
    other = threading.Thread(target=lambda: client.post(
        "/api/sessions", json={"description": "someone else's nine dogs", "n": 9}))
    other.start()
    page.wait_for_timeout(300)
    page.click("#refine")
    page.wait_for_selector("#cards[data-ready='2']", timeout=90_000)
    other.join()
    page.wait_for_function("!document.body.dataset.busy", timeout=60_000)
    samples = check_waits(waits(page), "refine-note")
    frames = [s["learned"] for s in samples if s["learned"] is not None]
    # two frames of the learned viewer during the request differ: it moved during the wait
    assert len(set(frames)) >= 2, [(x["t"], x["learned"]) for x in samples]
    lap(f"refined ({len(samples)} samples over the wait, {len(set(frames))} distinct learned frames)")
    # every card says how it differs from the last result
    relations = page.locator("#cards .card .relation").all_inner_texts()
    assert len(relations) == 4 and all(r.strip() for r in relations), relations
    assert page.locator("#lineage").is_visible() and "round 1" in page.inner_text("#lineage")
    assert page.inner_text("#round-label") == "round 2"
    assert page.evaluate("document.activeElement.classList.contains('card')")
    shot(page, "2-refine-1280", full=True)

    # round 2: rank it (reversed), learn; both rounds' results play side by side
    page.focus("#cards .card >> nth=3")
    for _ in range(3):
        page.keyboard.press("ArrowLeft")
    page.click("#learn")
    page.wait_for_selector("#learned-canvas[data-partial='false']", timeout=60_000)
    page.wait_for_function("!document.body.dataset.busy && document.querySelectorAll('#round-list canvas').length === 2",
                           timeout=60_000)
    waits(page)

    # save, a duplicate name, save as new
    page.fill("#save-name", "browser bounce")
    page.click("#save")
    page.wait_for_selector("#behaviours li.item:has-text('browser bounce')", timeout=30_000)
    assert "Saved “browser bounce”" in page.inner_text("#save-note")
    page.fill("#save-name", "Browser Bounce")
    page.click("#save")
    page.wait_for_selector("#save-as-new:not([hidden])", timeout=30_000)
    assert "already" in page.inner_text("#learned-error")
    page.click("#save-new")
    page.wait_for_selector("#behaviours li.item:has-text('Browser Bounce 2')", timeout=30_000)
    # rename and delete from the library
    item = page.locator("#behaviours li.item:has-text('Browser Bounce 2')")
    item.get_by_role("button", name="Rename").click()
    page.fill("#behaviours form.rename input", "bouncy twin")
    page.click("#behaviours form.rename button[type=submit]")
    page.wait_for_selector("#behaviours li.item:has-text('bouncy twin')", timeout=30_000)
    page.locator("#behaviours li.item:has-text('bouncy twin')").get_by_role("button", name="Delete").click()
    page.click("#behaviours .confirm button.danger")
    page.wait_for_function("!document.querySelector('#behaviours').textContent.includes('bouncy twin')", timeout=30_000)
    names = [b["name"] for b in client.get("/api/behaviours").json()["behaviours"]]
    assert "browser bounce" in names and "bouncy twin" not in names

    # accessibility: axe-core finds nothing serious or critical (details open, library full)
    if not AXE.exists():
        pytest.fail(f"axe-core is missing ({AXE}); scripts/install --test installs it")
    page.add_script_tag(path=str(AXE))
    result = page.evaluate("axe.run(document, { resultTypes: ['violations'] })")
    bad = [(v["id"], v["impact"], [n["target"] for n in v["nodes"]][:3]) for v in result["violations"]
           if v["impact"] in ("serious", "critical")]
    assert not bad, json.dumps(bad, indent=1)

    # a second session; a failed request then hides nothing of it
    page.fill("#description", "a tired old dog walking home")
    page.click("#propose")
    page.wait_for_selector("#cards[data-ready='1']", timeout=90_000)
    waits(page)
    second_session = page.evaluate("location.hash")
    assert second_session != first_session
    cards_before = card_labels(page)
    page.evaluate("document.querySelector('#description').value = 'a dog \\ud800'")  # a lone surrogate
    page.click("#propose")
    page.wait_for_selector("#describe-error:not([hidden])", timeout=30_000)
    assert page.evaluate("location.hash") == second_session and card_labels(page) == cards_before
    assert page.locator("#rank").is_visible()
    page.fill("#description", "a tired old dog walking home")  # a valid edit clears the error
    assert page.locator("#describe-error").is_hidden()

    # Back: the previous session's page (its round 2), then its round 1; Forward again
    page.go_back()
    page.wait_for_function(f"location.hash.includes('{sid}') && document.querySelector('#description').value === 'a proud and bouncy dog' && document.querySelector('#round-label').textContent === 'round 2'", timeout=30_000)
    page.wait_for_selector("#cards[data-ready='2']", timeout=30_000)
    assert page.locator("#learned").is_visible()
    page.go_back()
    page.wait_for_selector("#cards[data-ready='1']", timeout=30_000)
    assert page.inner_text("#round-label") == "round 1" and page.locator("#past-round").is_visible()
    assert card_labels(page) == ["C", "B", "A", "D"]  # that round as it was ranked
    page.go_forward()
    page.go_forward()
    page.wait_for_function(f"location.hash === '{second_session}' && document.querySelector('#description').value === 'a tired old dog walking home'", timeout=30_000)
    # recent sessions list both
    recent = page.locator("#recent-list a").all_text_contents()
    assert recent[:2] == ["a tired old dog walking home", "a proud and bouncy dog"]

    # reload: the session comes back, the restored description's counter right
    page.reload()
    page.wait_for_selector("#cards[data-ready='1']", timeout=60_000)
    assert page.inner_text("#char-count") == f"{len('a tired old dog walking home')} / 500"

    # the phone: one column, move buttons that point up and down, nothing wider than the screen
    page.set_viewport_size({"width": 390, "height": 844})
    page.wait_for_function("document.querySelector('#cards').dataset.axis === 'vertical'", timeout=10_000)
    assert page.locator("#cards .card >> nth=1").locator("button.up").inner_text() == "▲"
    assert page.evaluate("document.scrollingElement.scrollWidth") <= 390
    shot(page, "3-phone-390", full=True)
    lap("done")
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
