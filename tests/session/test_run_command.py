"""`rehab-studio run`: a recorded session from a template or a file, JSON results, the closing
line naming the folder, and one-line refusals (exit 2) for bad input."""
import json
import subprocess
import sys

import pytest

from studio.cli import main
from studio.recording import open_session


def test_run_records_a_session_and_says_where(tmp_path, capsys):
    folder = tmp_path / "s1"
    assert main(["run", "drawer", "--seconds", "1.5", "-o", str(folder)]) == 0
    out = capsys.readouterr().out
    assert out.strip().splitlines()[-1].startswith(f"recorded in {folder}")
    recorded = open_session(folder)
    assert recorded.status == "completed" and recorded.metadata["task_hash"].startswith("sha256:")
    assert recorded.metadata["parameters"]["mode"] == "practice"
    t, x = recorded.signal("patient.position")
    assert len(t) == 1500 and x.shape == (1500, 3)
    assert recorded.units["hand.force"] == "N" and [e.payload["mode"] for e in recorded.events("mode")] == ["practice"]


def test_run_json_from_a_task_file(tmp_path, capsys):
    from tasks import templates

    path = tmp_path / "bar.json"
    path.write_text(templates.make("bar_lift").dumps())
    assert main(["run", str(path), "--seconds", "1", "-o", str(tmp_path / "s"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["status"] == "completed" and result["ticks"] == 1000 and result["dropped"] == 0
    assert set(result["goals"]) == {"level"} and result["recorded"] == str(tmp_path / "s")


@pytest.mark.parametrize("argv, words", [
    (["run", "no_such_task"], "neither a task file nor a template"),
    (["run", "drawer", "--mode", "assist"], "--model"),
    (["run", "drawer", "--seconds", "-1"], "--seconds"),
    (["run", "drawer", "--robot", "udp"], "--controller"),
])
def test_bad_input_is_one_line_and_exit_2(argv, words, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "studio", *argv, "-o", str(tmp_path / "x")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert words in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()  # nothing half-written
