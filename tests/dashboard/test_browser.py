"""The dashboard in headless Chromium, as a therapist and a patient use it: log in, start four
sessions with virtual patients, watch them progress, e-stop one while the others go on, mark
demonstrations, learn a model and start it in assist mode, open a session's page; a patient's
login sees only their own sessions. Sessions run on simulated time (fast)."""

import pytest

from .conftest import wait_for

pytestmark = [pytest.mark.browser, pytest.mark.xdist_group("browser"), pytest.mark.slow]


def _cards(page):
    return page.eval_on_selector_all(".card", """cards => cards.map(c => ({id: c.dataset.liveId,
        status: c.dataset.status, progress: +c.dataset.progress, time: +c.dataset.time,
        mode: c.querySelector('.mode').textContent, title: c.querySelector('.title').textContent,
        assistance: c.querySelector('.assistance').textContent}))""")


def _until(page, predicate, message, timeout=90):
    """The cards once `predicate(cards)` holds."""
    def check():
        cards = _cards(page)
        return cards if predicate(cards) else None
    return wait_for(check, timeout, message, every=0.25)


LONG_S = 600.0  # a session the test stops itself (fast, a quick machine ran 40 s of one in under 2 s)


def _start(page, task, seconds, mode="practice", model=""):
    page.select_option("#task", task)
    page.select_option("#mode", mode)
    page.select_option("#model", model)
    page.fill("#seconds", str(seconds))
    page.click("#start-button")


def test_a_therapist_runs_four_sessions_estops_one_learns_and_assists(dashboard, clinic, logged_in_page):
    p1, p2 = clinic["patients"]
    page = logged_in_page("ann")
    page.wait_for_selector("#task option", state="attached")
    # a wrong task name never reaches the page's list; the form's own refusals show in the page
    page.fill("#seconds", "-3")
    page.click("#start-button")
    page.wait_for_selector("#message.error:has-text('seconds: must be')")

    for _ in range(3):
        _start(page, "drawer", LONG_S)
    page.click(f"#patients li[data-patient-id='{p2}']")
    _start(page, "drawer", LONG_S)
    cards = _until(page, lambda cs: len(cs) == 4 and all(c["status"] == "running" and c["time"] > 0.2 for c in cs),
                   "four sessions running")
    first = {c["id"]: c["progress"] for c in cards}
    cards = _until(page, lambda cs: all(c["progress"] > first[c["id"]] + 0.005 for c in cs), "progress to grow")

    stopped = cards[0]["id"]
    page.click(f".card[data-live-id='{stopped}'] button[data-command='estop']")
    cards = _until(page, lambda cs: next(c for c in cs if c["id"] == stopped)["status"] == "e-stopped", "the e-stop")
    held = {c["id"]: c["time"] for c in cards}
    cards = _until(page, lambda cs: all(c["time"] > held[c["id"]] + 0.3 for c in cs if c["id"] != stopped),
                   "the other three to go on")
    assert [c["status"] for c in cards if c["id"] != stopped] == ["running"] * 3
    assert next(c for c in cards if c["id"] == stopped)["time"] == held[stopped]  # it holds
    page.wait_for_selector(f".card[data-live-id='{stopped}'] .safety:has-text('holding')")
    page.click("#stop-all")
    _until(page, lambda cs: all(c["status"] in ("stopped", "e-stopped") for c in cs), "stop-all")

    # a demonstration of the bar, marked good (a practice session bad), a model learnt from it
    page.click(f"#patients li[data-patient-id='{p1}']")
    _start(page, "bar_lift", 4, mode="demonstrate")
    _until(page, lambda cs: any(c["status"] == "completed" for c in cs), "the demonstration to end")
    row = page.wait_for_selector("#sessions tbody tr:has(td:text-is('demonstrate'))")
    row.query_selector("button[data-q='good']").click()
    page.wait_for_selector("#sessions tbody tr:has(td:text-is('demonstrate')) td.quality:text-is('good')")
    page.click("#sessions tbody tr:has(td:text-is('practice')) button[data-q='bad']")
    page.wait_for_selector("#sessions tbody tr:has(td:text-is('practice')) td.quality:text-is('bad')")
    page.click("#learn")
    model = page.wait_for_selector("#models li")
    model_id = model.get_attribute("data-model-id")
    assert "gmr" in model.text_content() and "bar lift" in model.text_content()

    _start(page, "bar_lift", 30, mode="assist", model=model_id)
    cards = _until(page, lambda cs: any(c["mode"] == "assist" and c["status"] == "running" for c in cs),
                   "the assist session to run")
    assisted = next(c for c in cards if c["mode"] == "assist")
    assert assisted["assistance"].startswith("1.00")
    card = f".card[data-live-id='{assisted['id']}']"
    page.eval_on_selector(f"{card} .assist-level", "el => { el.value = '0.5'; }")
    page.click(f"{card} button[data-command='assistance']")  # a live change, within 0..1
    page.wait_for_selector(f"{card} .assistance:text-matches('^0\\.50')")
    page.wait_for_selector(f"{card} .change:has-text('assistance 0.5 by ann')")
    page.click(f".card[data-live-id='{assisted['id']}'] button[data-command='stop']")

    # a session's page opens from the list
    with page.expect_navigation():
        page.click("#sessions tbody tr:has(td:text-is('demonstrate')) a")
    assert page.text_content("h1").startswith("Session") and "bar lift" in page.text_content("h1")
    assert "demonstration: good" in page.text_content("body")
    with page.expect_navigation():
        page.click("#report")  # the session report, rendered from the recording
    assert page.text_content("h1").startswith("Session report") and page.query_selector("img") is not None

    # the patient's own login: only their sessions and their live sessions, no controls
    own = logged_in_page("pat")
    own.wait_for_selector("#sessions tbody tr")
    listed = own.eval_on_selector_all("#sessions tbody tr", "rows => rows.map(r => +r.dataset.sessionId)")
    mine = {s["id"] for s in _sessions_of(clinic, p1)}
    assert listed and set(listed) == mine
    own.wait_for_selector(".card")
    assert all(f"patient {p1}" in c["title"] for c in _cards(own))
    assert not own.is_visible("#start") and not own.is_visible(".card .controls")
    with own.expect_navigation():
        own.click("#progress-report")  # their progress across their sessions
    assert "progress" in own.text_content("h1").lower()


def _sessions_of(clinic, patient_id):
    from studio.clinic import records

    return records.list_sessions(clinic["store"], clinic["ann"], patient_id)


def test_a_therapist_changes_a_running_sessions_difficulty_and_a_bad_level_is_named(dashboard, clinic, logged_in_page):
    page = logged_in_page("ann")
    page.wait_for_selector("#task option", state="attached")
    _start(page, "drawer", LONG_S)
    cards = _until(page, lambda cs: len(cs) == 1 and cs[0]["status"] == "running", "the session to run")
    card = f".card[data-live-id='{cards[0]['id']}']"
    page.wait_for_selector(f"{card} .difficulty:text-is('light')")
    page.select_option(f"{card} .level-select", "heavy")
    page.click(f"{card} button[data-command='difficulty']")
    page.wait_for_selector(f"{card} .difficulty:text-is('heavy')")
    page.wait_for_selector(f"{card} .change:has-text('difficulty heavy by ann')")
    # a level the task doesn't define (a stale page, a hand-made request) is refused in the page
    page.eval_on_selector(f"{card} .level-select", "el => el.add(new Option('brutal', 'brutal', true, true))")
    page.click(f"{card} button[data-command='difficulty']")
    page.wait_for_selector("#message.error:has-text(\"difficulty: the task has no level 'brutal' "
                           "(levels: heavy, light, loaded)\")")
    assert page.text_content(f"{card} .difficulty") == "heavy"
    page.click(f"{card} button[data-command='stop']")
    _until(page, lambda cs: cs[0]["status"] == "stopped", "the stop")
