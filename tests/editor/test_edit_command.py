"""`rehab-studio edit` as a user starts it: prints the URL (with a token beyond loopback), serves the page."""

import http.client
import os
import re
import signal
import subprocess
import sys
import time
from urllib.parse import urlsplit

import pytest

from studio.cli import main


def _start(args, tmp_path):
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "studio", "edit", *args, "--port", "0",
                             "--tasks-dir", str(tmp_path), "--no-autosave"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    deadline = time.monotonic() + 60
    lines = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        match = re.search(r"Rehab Studio editor: (\S+)", line)
        if match:
            return proc, match.group(1)
    proc.kill()
    raise AssertionError("no URL printed:\n" + "".join(lines))


def _get(url, path=None):
    parts = urlsplit(url)
    conn = http.client.HTTPConnection("127.0.0.1", parts.port, timeout=10)
    conn.request("GET", path if path is not None else (parts.path + ("?" + parts.query if parts.query else "")))
    response = conn.getresponse()
    response.read()
    conn.close()
    return response


@pytest.fixture
def started():
    procs = []
    yield procs
    hung = []
    for proc in procs:  # Ctrl+C, even right after the URL was printed, stops the editor cleanly
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=30)
            assert code == 0, f"exit {code} after Ctrl+C; the editor printed:\n{proc.stdout.read()}"
        except subprocess.TimeoutExpired:
            proc.kill()
            hung.append(proc.args)
    assert not hung, f"still running 30 s after Ctrl+C: {hung}"


def test_loopback_serves_without_token(tmp_path, started):
    proc, url = _start(["--template", "painting_wall"], tmp_path)
    started.append(proc)
    assert url.startswith("http://127.0.0.1:") and "token" not in url
    assert _get(url).status == 200


def test_other_interface_prints_token_and_refuses_without(tmp_path, started):
    proc, url = _start(["--host", "0.0.0.0"], tmp_path)
    started.append(proc)
    assert re.search(r"\?token=[\w-]{20,}$", url)
    assert _get(url, "/").status == 401
    assert _get(url).status == 303  # with the token: cookie set, on to the page


@pytest.mark.parametrize("argv, field", [
    (["edit", "--template", "no_such_template"], "no_such_template"),
    (["edit", "--port", "70000"], "--port"),
])
def test_bad_arguments_exit_2(argv, field, tmp_path, capsys):
    assert main([*argv, "--tasks-dir", str(tmp_path)]) == 2
    assert field in capsys.readouterr().err


def test_arguments_choose_task_folder_and_file(tmp_path):
    import argparse

    import tasks
    from studio.commands.edit import _initial

    path = tasks.save(tasks.templates.make("drawer"), tmp_path / "drawer.json")

    def args(**kw):
        return argparse.Namespace(**{"task": None, "template": None, "tasks_dir": None, **kw})

    task, folder, name = _initial(args(task=str(path)))
    assert task == tasks.load(path) and folder == tmp_path and name == "drawer.json"
    task, folder, name = _initial(args(task=str(tmp_path / "new.json"), template="crate_lift"))
    assert task == tasks.templates.make("crate_lift") and name == "new.json"  # created on first save
    task, _, name = _initial(args(template="bar_lift", tasks_dir=str(tmp_path)))
    assert name == "bar_lift.json"
    with pytest.raises(ValueError, match="--template"):
        _initial(args(task=str(path), template="drawer"))
    with pytest.raises(ValueError, match="tasks-dir"):
        _initial(args(task=str(path), tasks_dir=str(tmp_path / "elsewhere")))


def test_readme_main_job_command_starts_the_editor_on_a_template(tmp_path, started):
    """The README's main-job line (`rehab-studio edit --template NAME`) opens that template and serves it."""
    import argparse
    import shlex
    from pathlib import Path

    import tasks
    from studio.commands.edit import _initial, register

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    line = next(line for line in readme.splitlines() if "rehab-studio edit --template" in line)
    words = shlex.split(line[line.index("rehab-studio edit"):].split("#")[0])[2:]
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["edit", *words])
    task, _, name = _initial(args)
    assert task == tasks.templates.make(args.template) and name == f"{args.template}.json"
    proc, url = _start(words, tmp_path)
    started.append(proc)
    assert _get(url).status == 200
