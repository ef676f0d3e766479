"""The README's example commands run as written (issue 15, item 9), from a copy of examples/."""

import glob
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SECTION = "## Try it on the example files"


def readme_example_commands() -> list[str]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```\n(.*?)```", section, flags=re.S)
    return [line.split("  #")[0].strip() for block in blocks for line in block.splitlines()
            if line.startswith("rehab-studio ")]


def test_the_section_uses_the_shipped_examples():
    commands = readme_example_commands()
    assert len(commands) >= 6
    used = {m for c in commands for m in re.findall(r"examples/[\w/*.]+", c)}
    for pattern in used:
        assert glob.glob(str(REPO / pattern)), pattern
    for kind in ("learn --mode consecutive", "learn examples", "compare ff", "compare arm", "reproduce"):
        assert any(kind in c for c in commands), kind


@pytest.mark.slow
def test_readme_example_commands_run_as_written(tmp_path):
    shutil.copytree(REPO / "examples", tmp_path / "examples")
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl"}
    for command in readme_example_commands():
        words = shlex.split(command)
        argv = []
        for word in words[1:]:  # the shell's globbing, in the README's folder
            argv += sorted(glob.glob(word, root_dir=tmp_path)) or [word] if "*" in word else [word]
        run = subprocess.run([sys.executable, "-m", "studio", *argv], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, (command, run.stderr)
        if words[1] == "compare":
            assert "Verdict: " in run.stdout, command
