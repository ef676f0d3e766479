import os
import signal
from pathlib import Path

import pytest

# MuJoCo's offscreen renderer on a machine without a screen or GPU.
os.environ.setdefault("MUJOCO_GL", "egl")

# A test run started in the background by a non-interactive shell (`... &` in a script) inherits
# SIGINT ignored, and so would every command a test starts (Python leaves an ignored SIGINT ignored):
# the tests that stop a command with Ctrl+C would then wait for it in vain. A handler here is reset
# to the default in each child, so their Ctrl+C is live again.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# Debian's Chromium, driven by Playwright (no browser download): one per test worker, shared by the
# editor's and the dashboard's browser tests (they run in one xdist group).
CHROMIUM = os.environ.get("REHAB_STUDIO_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"]


@pytest.fixture(scope="session")
def chromium():
    if not Path(CHROMIUM).exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (scripts/setup --dev installs Debian's chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


def pytest_collection_modifyitems(config, items):
    """Tests sharing a module-scoped fixture run on one xdist worker (`--dist loadgroup`): split
    between workers, each worker would build the fixture again (a study's run, a recorded session:
    up to minutes). A test already in a group stays in it."""
    for item in items:
        if next(item.iter_markers("xdist_group"), None) is not None:
            continue
        info = getattr(item, "_fixtureinfo", None)
        params = getattr(getattr(item, "callspec", None), "params", {})
        # a parametrized fixture is one instance per parameter: each its own group
        shared = sorted(f"{name}[{params[name]}]" if name in params else name
                        for name, defs in (info.name2fixturedefs.items() if info else ())
                        if defs and defs[-1].scope == "module")
        if shared:
            item.add_marker(pytest.mark.xdist_group(f"{item.path.name}:{'+'.join(shared)}"))


@pytest.fixture
def start_loopback(tmp_path_factory):
    """`start_loopback(key_file, *options, tool_of=None)` starts the loopback controller (`python -m
    haptics.drivers.loopback`) on a free port of 127.0.0.1 and returns (process, (host, port)); every
    one still running when the test ends is thawed (a test may have frozen it) and stopped.
    tool_of: a template's name, whose task's tool (its mass and centre of mass as the task models
    them) the loopback's arm carries, as a real arm carries its tool. The process's `missed_log`
    is where the loopback logs the cycles it misses on the wall clock (`loopback.missed_cycles`)."""
    import subprocess
    import sys

    started = []

    def start(key_file, *options, tool_of=None):
        if tool_of is not None:
            from studio.session.runtime import tool_load
            from tasks import templates

            load = tool_load(templates.make(tool_of))
            options += ("--tool-mass", repr(load.mass_kg), "--tool-com", ",".join(map(repr, load.com_sensor_m)))
        missed_log = tmp_path_factory.mktemp("loopback") / "missed.log"
        process = subprocess.Popen([sys.executable, "-m", "haptics.drivers.loopback", "--key", str(key_file),
                                    "--port", "0", "--missed-log", str(missed_log), *options],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        process.missed_log = missed_log
        started.append(process)
        line = process.stdout.readline()
        assert line.startswith("loopback: listening on 127.0.0.1:"), line + process.stderr.read()
        return process, ("127.0.0.1", int(line.rsplit(":", 1)[1]))

    yield start
    for process in started:
        if process.poll() is None:
            process.send_signal(signal.SIGCONT)
            process.terminate()
        process.communicate(timeout=30)


@pytest.fixture
def compiled_and_python():
    """`compiled_and_python(script)` runs the Python `script` twice, with numba's kernels compiled
    and as plain Python (NUMBA_DISABLE_JIT=1), each in a fresh interpreter in the repository, and
    returns what each printed as a JSON list or Python literal, as numpy arrays (compiled first)."""
    import ast
    import subprocess
    import sys

    import numpy as np

    def run(script: str) -> list:
        runs = []
        for disable in ("0", "1"):
            done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                                  env={**os.environ, "NUMBA_DISABLE_JIT": disable}, cwd=Path(__file__).parents[1])
            runs.append(np.array(ast.literal_eval(done.stdout.strip())))
        return runs

    return run
