"""End to end in a real browser: Playwright driving Debian's Chromium, headless, against the
real server. The whole loop as a person goes through it: describe, wait (progress in sight,
animations playing), rank by keyboard, drag and a tie, learn (a confirmation first for an
untouched order), read the result (confidence, legend, details, robot commands), refine
(every card says how it differs from the last result), save (unique names), Back and Forward
over sessions and rounds, a failed request that hides nothing, reload, an axe-core scan, and
the phone layout."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from gaitpref.bench.browser import ARGS, CHROMIUM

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
    assert len(relations) == 8 and all(r.strip() for r in relations), relations
    # four new candidates, then round one's four shown again, each saying where it was ranked
    again = page.locator("#cards .card .again").all_inner_texts()
    assert len(again) == 4 and all(a.startswith("again: round 1, ranked ") for a in again), again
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


def _block_simulator(server, count: int = 2) -> list[threading.Thread]:
    """Someone else's requests, taking the simulator first: a wait long enough to reload in."""
    threads = [threading.Thread(target=lambda i=i: server.client().post(
        "/api/sessions", json={"description": f"someone else's nine dogs {i}", "n": 9}))
        for i in range(count)]
    for t in threads:
        t.start()
    return threads


def test_a_page_a_person_can_trust(page, server, client):
    """Issue 22: a reload at any point of a wait comes back to the session and its wait (the
    direction words on the way); messages go with their place; the robot steps; the gait in
    one sentence; not understood and cut descriptions said beside them; the library's rights,
    focus and Escape; touch dragging and its help on a phone."""
    page.goto(server.url + "/")
    page.wait_for_function("document.body.dataset.app === 'ready'")

    # 5. a pasted text over the limit is cut, and the page says so beside the description
    page.context.grant_permissions(["clipboard-read", "clipboard-write"])
    page.evaluate("navigator.clipboard.writeText('a dog '.repeat(400))")
    page.focus("#description")
    page.keyboard.press("Control+V")
    assert page.evaluate("document.querySelector('#description').value.length") == 500
    assert "the text was 2400 characters long" in page.inner_text("#cut-note")
    page.keyboard.press("Backspace")  # edited: the note has said its piece
    assert page.locator("#cut-note").is_hidden()

    # 1. a new session is in the URL and the recent list from its first line; a reload in the
    # middle of the wait comes back to it and to its wait
    blockers = _block_simulator(server)
    page.fill("#description", "a nervous rescue dog creeping forward")
    page.fill("#n", "2")
    page.click("#propose")
    page.wait_for_function("location.hash.includes('session=')", timeout=30_000)
    hash_ = page.evaluate("location.hash")
    sid = hash_.split("session=")[1].split("&")[0]
    assert "a nervous rescue dog creeping forward" in page.locator("#recent-list").inner_text()
    assert page.locator("#cards .card").count() == 0  # nothing simulated yet: it waits
    page.reload()
    page.wait_for_selector("body[data-resumed='round']", timeout=15_000)
    assert page.evaluate("location.hash") == hash_
    assert page.input_value("#description") == "a nervous rescue dog creeping forward"
    assert page.locator("#rank-progress").is_visible() and page.locator("#propose-note.busy").count() == 1
    page.wait_for_selector("#cards[data-ready='1']", timeout=120_000)
    assert page.locator("body[data-resumed]").count() == 0 and not page.evaluate("document.body.dataset.busy")
    for t in blockers:
        t.join()
    # the direction words: every candidate creeps forward (the nearest entries back away)
    assert all(c["omega"][0] > 0 for c in client.get(f"/api/sessions/{sid}").json()["rounds"][0]["candidates"])

    # ... and a reload while it learns comes back to the learning
    page.focus("#cards .card >> nth=1")
    page.keyboard.press("ArrowLeft")
    blockers = _block_simulator(server)
    page.wait_for_timeout(500)  # they have the simulator
    page.click("#learn")
    # the ranking is stored before its fit starts: reload once the server has it
    import time
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not client.get(f"/api/sessions/{sid}").json()["rounds"][0]["ranking"]:
        time.sleep(0.05)
    page.reload()
    page.wait_for_selector("body[data-resumed='result']", timeout=15_000)
    assert page.locator("#learned-progress").is_visible()
    page.wait_for_selector("#learned-status[data-state='playing']", timeout=120_000)
    page.wait_for_function("!document.body.dataset.busy", timeout=60_000)
    for t in blockers:
        t.join()
    assert page.evaluate("location.hash") == hash_

    # 4. the gait in one sentence, its spread without brackets in brackets
    gait_line = page.locator("#confidence dd").nth(2).inner_text()
    assert gait_line.count("(") <= 1, gait_line
    # 3. the robot: first the one-time install with its commands, then this behaviour's steps,
    # each publisher (runs until stopped) in its own terminal, and one script for all of it
    page.click("#robot summary")
    page.click("#robot-install summary")
    install = page.inner_text("#robot-install-steps")
    for word in ("gaitpref export learned", "scp ", "colcon build", "spawner"):
        assert word in install
    steps = page.locator("#robot-steps > li").all_inner_texts()
    assert "switch_controllers" in steps[0]
    pubs = [s for s in steps if "pub -r 10" in s]
    assert len(pubs) == 2 and len({s.split("(terminal ")[1][0] for s in pubs}) == 2
    assert "trap stop" in page.inner_text("#robot-shell")
    shot(page, "5-robot-1280", full=True)

    # 6 and 2. save; the note belongs to this session; a rename clash goes with its item
    page.fill("#save-name", "trust one")
    page.click("#save")
    page.wait_for_selector("#behaviours li.item:has-text('trust one')", timeout=30_000)
    page.fill("#save-name", "trust two")
    page.click("#save")
    page.wait_for_selector("#behaviours li.item:has-text('trust two')", timeout=30_000)
    assert "Saved “trust two”" in page.inner_text("#save-note")
    two = page.locator("#behaviours li.item:has-text('trust two')")
    assert two.locator(".yours").count() == 1
    two.get_by_role("button", name="Rename").click()
    page.keyboard.press("Escape")  # Escape cancels, focus back on its Rename button
    page.wait_for_selector("#behaviours form.rename", state="detached")
    assert page.evaluate("document.activeElement.getAttribute('aria-label')") == "Rename trust two"
    page.keyboard.press("Enter")
    page.fill("#behaviours form.rename input", "TRUST ONE")
    page.click("#behaviours form.rename button[type=submit]")
    page.wait_for_selector("#library-error:not([hidden])")
    assert "already" in page.inner_text("#library-error")
    page.click("#behaviours form.rename button:has-text('Cancel')")
    # the clash goes with its form: Cancel rebuilds the list from the server, then clears it
    page.wait_for_selector("#library-error", state="hidden", timeout=10_000)
    page.locator("#behaviours li.item:has-text('trust one')").get_by_role("button", name="Rename").click()
    page.fill("#behaviours form.rename input", "trust won")
    page.click("#behaviours form.rename button[type=submit]")
    page.wait_for_selector("#behaviours li.item:has-text('trust won')")
    assert page.evaluate("document.activeElement.getAttribute('aria-label')") == "Rename trust won"
    # delete: focus on the next entry's Play
    names = page.locator("#behaviours li.item .name").all_inner_texts()
    page.locator("#behaviours li.item:has-text('trust two')").get_by_role("button", name="Delete").click()
    page.click("#behaviours .confirm button.danger")
    page.wait_for_function("!document.querySelector('#behaviours').textContent.includes('trust two')")
    following = names[names.index("trust two") + 1] if names.index("trust two") + 1 < len(names) else None
    focused = page.evaluate("document.activeElement.getAttribute('aria-label') || document.activeElement.id")
    assert focused == (f"Play {following}" if following else "library-h"), focused
    # who may change what, and why: another browser (no saved keys) on no session sees Play
    # only, and says why; on the session's own link it may change what that session saved
    page.evaluate("localStorage.removeItem('gaitpref.owned')")
    page.goto(server.url + "/")
    page.wait_for_selector("#behaviours li.item:has-text('trust won')")
    won = page.locator("#behaviours li.item:has-text('trust won')")
    assert won.get_by_role("button", name="Rename").count() == 0
    assert "only that session can rename or delete it" in won.inner_text()
    assert "Only the session a behaviour was saved from" in page.inner_text("#library-rights")
    assert page.locator("#save-note .words").inner_text() == ""  # not under another page
    page.goto(server.url + "/" + hash_)
    page.wait_for_selector("#cards[data-ready]", timeout=60_000)
    page.wait_for_function("document.querySelector('#behaviours li.item .yours') !== null", timeout=30_000)
    assert page.locator("#behaviours li.item:has-text('trust won')").get_by_role("button", name="Rename").count() == 1

    # 2. "rank round 2 first" goes while round 2 is learned; another session's result never shows
    page.click("#refine")
    page.wait_for_selector("#cards[data-ready='2']", timeout=90_000)
    page.wait_for_function("!document.body.dataset.busy", timeout=60_000)
    assert "Rank round 2 first" in page.inner_text("#refine-note")
    page.focus("#cards .card >> nth=1")
    page.keyboard.press("ArrowLeft")
    page.click("#learn")
    page.wait_for_selector("#learn-note.busy", timeout=10_000)
    assert "Rank round 2" not in page.inner_text("#refine-note")
    page.wait_for_function("!document.body.dataset.busy", timeout=90_000)
    # 5. a description the prior does not understand says so beside it; switching sessions
    # shows nothing of the last session's result, not even for a moment
    page.fill("#description", "一只紧张的狗")
    page.click("#propose")
    page.wait_for_selector("#cards[data-ready='1']", timeout=90_000)
    assert page.locator("#understood-note").is_visible() and "not understood" in page.inner_text("#understood-note")
    shot(page, "6-not-understood-1280")
    # sampled every 5 ms: the learned panel must never be up while this session is in the URL
    page.evaluate("""() => { window.__sawOld = false; const here = location.hash;
      setInterval(() => { if (location.hash === here && !document.querySelector('#learned').hidden)
        window.__sawOld = true; }, 5); }""")
    page.go_back()
    page.wait_for_function(f"location.hash.includes('{sid}')")
    page.wait_for_selector("#cards[data-ready]", timeout=60_000)
    assert page.locator("#understood-note").is_hidden()  # it was said of the other session
    page.go_forward()
    page.wait_for_selector("#cards[data-ready='1']", timeout=60_000)
    assert page.locator("#learned").is_hidden()
    assert not page.evaluate("window.__sawOld")

    # 7. the phone: touch help, and a touch drag moves the card (pointer events)
    page.set_viewport_size({"width": 390, "height": 844})
    cdp = page.context.new_cdp_session(page)
    cdp.send("Emulation.setTouchEmulationEnabled", {"enabled": True, "maxTouchPoints": 5})
    page.reload()
    page.wait_for_selector("#cards[data-ready='1']", timeout=60_000)
    page.wait_for_function("document.querySelector('#cards').dataset.axis === 'vertical'")
    assert page.locator("#rank-help .touch-help").is_visible() and page.locator("#rank-help .keys-help").is_hidden()
    before = card_labels(page)
    second = page.locator("#cards .card >> nth=1").locator(".card-head")
    second.scroll_into_view_if_needed()
    first_box = page.locator("#cards .card >> nth=0").bounding_box()
    box = second.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    scroll = page.evaluate("scrollY")
    cdp.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": x, "y": y}]})
    steps = 8
    for k in range(1, steps + 1):  # up onto the top half of the first card
        ty = y + (first_box["y"] + 10 - y) * k / steps
        cdp.send("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": [{"x": x, "y": ty}]})
    cdp.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
    page.wait_for_function(f"[...document.querySelectorAll('#cards .card .label')].map(e => e.textContent).join('') === '{before[1] + before[0]}'",
                           timeout=5_000)
    assert abs(page.evaluate("scrollY") - scroll) < 60  # the card moved, not the page
    shot(page, "4-phone-touch-390", full=True)
    assert not page.errors, page.errors
