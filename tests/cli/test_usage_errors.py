"""Usage errors (unknown command, a bad option value) are input errors: exit 2, one line, no usage dump."""

import subprocess
import sys

import pytest


@pytest.mark.parametrize("argv, named", [
    (["bogus"], "bogus"),
    (["simulate", "--seconds", "abc"], "--seconds"),
    (["compile"], "file"),
    (["run", "drawer", "--approach"], "--approach: moves a real arm"),  # in sim the arm starts at the handle
])
def test_usage_errors_are_one_line_naming_the_problem(argv, named):
    run = subprocess.run([sys.executable, "-m", "studio", *argv], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "Traceback" not in run.stderr


def test_help_still_exits_0():
    run = subprocess.run([sys.executable, "-m", "studio", "--help"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "simulate" in run.stdout
