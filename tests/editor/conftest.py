"""Browser-test harness: Debian's Chromium driven by Playwright (no `playwright install`), and the
editor served in-process on a free 127.0.0.1 port for each test.

No fixed sleeps: every step waits for an explicit condition, either in the page (Playwright's
auto-waiting locators and `expect`) or on the server (the session's document, viser's copy of a
field's value, a render round trip through the tab). Timeouts are generous because CI runs the
suite on two loaded cores; a condition that holds returns at once."""

import re
import time

import pytest

TIMEOUT_MS = 45_000
TIMEOUT_S = TIMEOUT_MS / 1000


@pytest.fixture
def editor_server(tmp_path):
    """A function starting an editor (session kwargs: task=, file_name=; server kwargs: host=, ...)."""
    from studio.editor.server import EditorServer
    from studio.editor.session import EditorSession
    from studio.editor.storage import TaskFolder

    started = []

    def start(task=None, file_name=None, host="127.0.0.1", autosave_delay_s=None):
        session = EditorSession(TaskFolder(tmp_path / "tasks"), task, file_name, autosave_delay_s=autosave_delay_s)
        server = EditorServer(session, host=host, port=0).start()
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()


class EditorPage:
    """A browser tab on the editor, driven through what a therapist sees: labels and buttons."""

    def __init__(self, page, server):
        self.page, self.server = page, server
        self.client = None  # this tab's viser client (known once its camera has been reported)

    def open(self, url=None):
        known = set(self.server.viser.get_clients())
        self.page.goto(url or self.server.url)
        return self._connected(known)

    def reload(self):
        known = set(self.server.viser.get_clients())
        self.page.reload()
        return self._connected(known)

    def _connected(self, known):
        self.page.get_by_text("Rehab Studio").first.wait_for(timeout=TIMEOUT_MS)
        self.page.get_by_role("tab", name="Library").wait_for(timeout=TIMEOUT_MS)
        # viser registers a client after its first camera message: then `client.camera` is this tab's.
        new = wait_until(lambda: [c for i, c in self.server.viser.get_clients().items() if i not in known],
                         message="the tab connected to the server")
        (self.client,) = new
        return self

    def synced(self):
        """Wait until this tab has applied every scene and GUI message sent to it so far and drawn a
        frame: a render request is queued behind them and answered only after they are applied."""
        self.client.get_render(48, 64, timeout=TIMEOUT_S)

    def tab(self, name):
        self.page.get_by_role("tab", name=name).click()

    def button(self, label):
        return self.page.get_by_role("button", name=label, exact=True)

    def click(self, label):
        self.button(label).click()

    def field(self, label):
        """The input next to the label (viser's text inputs are not tied to their label by id)."""
        exact = re.compile(f"^{re.escape(label)}$")
        row = self.page.locator("label", has_text=exact).locator("xpath=ancestor::*[.//input][1]")
        return row.locator("input").first

    def fill(self, label, value):
        """Type into a field and wait until the server holds the typed value: viser's page sends GUI
        messages through one sender throttled to 50 ms that keeps only the latest message, so a click
        sent before the value arrived could replace it."""
        self.field(label).fill(str(value))
        wait_until(lambda: self.server_value(label, value), message=f"the server got {label} = {value}")

    def server_value(self, label, value):
        """True if a server-side GUI input labelled `label` holds `value` (numbers compared as numbers)."""
        inputs = self.server.viser.gui._gui_input_handle_from_uuid.values()
        return any(getattr(h, "label", None) == label and _same_value(h.value, value) for h in list(inputs))

    def expect_text(self, text):
        self.page.get_by_text(text).first.wait_for(timeout=TIMEOUT_MS)

    def screen_point(self, world_xyz):
        """Pixel (x, y) in the page of a world point, from the camera this tab reported to the server
        (viser's camera: OpenCV axes, x right, y down, z forward; vertical field of view)."""
        import numpy as np

        camera = self.client.camera
        w, x, y, z = camera.wxyz
        rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                             [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                             [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        local = rotation.T @ (np.asarray(world_xyz, float) - camera.position)
        box = self.page.locator("canvas").first.bounding_box()
        focal = (box["height"] / 2) / np.tan(camera.fov / 2)
        return (box["x"] + box["width"] / 2 + focal * local[0] / local[2],
                box["y"] + box["height"] / 2 + focal * local[1] / local[2])

    def drag(self, start_xy, end_xy, steps=10):
        mouse = self.page.mouse
        mouse.move(*start_xy)
        mouse.down()
        for k in range(1, steps + 1):
            mouse.move(start_xy[0] + (end_xy[0] - start_xy[0]) * k / steps,
                       start_xy[1] + (end_xy[1] - start_xy[1]) * k / steps)
            self.page.wait_for_timeout(30)  # pace the pointer like a hand (input, not a sync)
        mouse.up()

    def shortcut(self, keys):
        """Press a key chord with no text field focused (a field would take Ctrl+Z for itself)."""
        self.page.evaluate("document.activeElement && document.activeElement.blur()")
        self.page.keyboard.press(keys)


def _same_value(held, wanted) -> bool:
    if isinstance(held, (int, float)) and not isinstance(held, bool):
        try:
            return float(held) == float(wanted)
        except ValueError:
            return False
    return str(held) == str(wanted)


def wait_until(predicate, timeout_s=TIMEOUT_S, message="condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {message}")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.when == "call":
        item.rep_call = report


@pytest.fixture
def open_page(chromium, request, tmp_path):
    """A function opening a new tab (own browser context) on an editor server. When the test fails,
    each tab's screenshot is left in the test's tmp_path for a look."""
    contexts = []

    def open_(server, url=None):
        context = chromium.new_context(viewport={"width": 1000, "height": 680})
        context.set_default_timeout(TIMEOUT_MS)
        contexts.append(context)
        return EditorPage(context.new_page(), server).open(url)

    yield open_
    failed = getattr(request.node, "rep_call", None) is not None and request.node.rep_call.failed
    for i, context in enumerate(contexts):
        if failed:
            for j, page in enumerate(context.pages):
                page.screenshot(path=str(tmp_path / f"failure-{i}-{j}.png"))
                print(f"screenshot: {tmp_path / f'failure-{i}-{j}.png'}")
        context.close()


@pytest.fixture
def until():
    return wait_until


@pytest.fixture
def served(tmp_path):
    """start(task=None, file_name=None) -> an EditorServer on a free 127.0.0.1 port, stopped after the test."""
    from studio.editor.server import EditorServer
    from studio.editor.session import EditorSession
    from studio.editor.storage import TaskFolder

    servers = []

    def start(task=None, file_name=None):
        session = EditorSession(TaskFolder(tmp_path), task, file_name, autosave_delay_s=None)
        server = EditorServer(session, port=0).start()
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.stop()
