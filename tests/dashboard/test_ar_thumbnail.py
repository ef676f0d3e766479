"""The projected AR view's thumbnail on a live session's card (issue 13): rendered off the session's
worker from its growing recording (studio.dashboard.thumbnails), it loads in the card and changes as
the session moves (what it shows, and a task without an AR set-up: test_thumbnails.py)."""

import pytest

from .conftest import wait_for
from .test_browser import LONG_S, _start

pytestmark = [pytest.mark.browser, pytest.mark.xdist_group("browser"), pytest.mark.slow]

PIXELS = """img => { if (!img.complete || !img.naturalWidth || img.hidden) return null;
    const c = document.createElement('canvas'); c.width = img.naturalWidth; c.height = img.naturalHeight;
    const g = c.getContext('2d'); g.drawImage(img, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data; let sum = 0, spread = 0;
    for (let i = 0; i < d.length; i += 4) { sum += d[i] + 2 * d[i + 1] + 3 * d[i + 2]; spread += Math.abs(d[i] - 24); }
    return {w: c.width, h: c.height, sum, spread, src: img.src}; }"""


def test_the_thumbnail_loads_and_follows_the_session(dashboard, clinic, logged_in_page):
    page = logged_in_page("ann")
    page.click(f"#patients li[data-patient-id='{clinic['patients'][0]}']")
    # fast, and long enough for a quick machine (on the wall clock, a realtime test of another
    # worker at SCHED_FIFO on the same core made it late enough to hold safe: nothing then moved)
    _start(page, "painting_wall", LONG_S)
    card = page.wait_for_selector(".card")
    thumb = card.query_selector(".ar-thumb")
    seen, renderer = {}, {}

    def new_image():
        thumbnails = getattr(dashboard.app.state, "thumbnails", None)  # the server's side, for a failure
        for drawn in (thumbnails.thumbs.values() if thumbnails else ()):
            renderer.update(frames=drawn.frames, error=drawn.error, done=drawn.done,
                            t=getattr(drawn.source, "t", None), progress=getattr(drawn.source, "progress", None))
        shot = thumb.evaluate(PIXELS)
        if shot and shot["spread"] > 0:  # drawn (the placeholder is a flat dark grey)
            seen.setdefault(shot["sum"], shot)
        return len(seen) >= 3

    try:
        wait_for(new_image, 90, "three different thumbnails while the session runs", every=0.4)
    except AssertionError as exc:
        raise AssertionError(f"{exc}: {len(seen)} seen, session {card.get_attribute('data-status')}, "
                             f"renderer {renderer}") from None
    shot = next(iter(seen.values()))
    assert (shot["w"], shot["h"]) == (320, 200) and "/ar.jpg" in shot["src"]
    assert card.get_attribute("data-status") == "running"
