"""Helpers for tests and benchmarks: a throwaway PostgreSQL server and synthetic session folders.

`TemporaryPostgres` runs `initdb` and `pg_ctl` in a temporary folder, listening on 127.0.0.1 only.
`initdb` refuses to run as root (CI runs as root), so as root the server runs as the unprivileged
user `nobody` (or REHAB_STUDIO_PG_USER).
"""

from __future__ import annotations

import glob
import json
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np


def postgres_bin() -> Path | None:
    """Folder of initdb/pg_ctl: REHAB_STUDIO_PG_BIN, Debian's newest /usr/lib/postgresql/N/bin, or PATH."""
    configured = os.environ.get("REHAB_STUDIO_PG_BIN")
    if configured:
        return Path(configured)
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=lambda p: int(Path(p).parts[-3]))
    if found:
        return Path(found[-1]).parent
    initdb = shutil.which("initdb")
    return Path(initdb).parent if initdb else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class TemporaryPostgres:
    """A private PostgreSQL server: `with TemporaryPostgres() as pg: pg.url("db")`."""

    def __init__(self, superuser: str = "rehab"):
        self.bin = postgres_bin()
        if self.bin is None or not (self.bin / "initdb").exists():
            raise RuntimeError("PostgreSQL is not installed (Debian: apt-get install postgresql; "
                               "scripts/setup --dev installs it)")
        self.superuser = superuser
        self.port = _free_port()
        self.folder = Path(tempfile.mkdtemp(prefix="rehab-pg-"))
        self.data = self.folder / "data"
        self._run_as = None
        if os.geteuid() == 0:
            self._run_as = pwd.getpwnam(os.environ.get("REHAB_STUDIO_PG_USER", "nobody"))
            os.chown(self.folder, self._run_as.pw_uid, self._run_as.pw_gid)

    def _run(self, *args: str) -> None:
        kwargs = {}
        if self._run_as is not None:
            kwargs = {"user": self._run_as.pw_uid, "group": self._run_as.pw_gid, "extra_groups": []}
        result = subprocess.run([str(a) for a in args], capture_output=True, text=True, cwd=self.folder,
                                env={**os.environ, "LC_ALL": "C"}, **kwargs)
        if result.returncode != 0:
            raise RuntimeError(f"{Path(args[0]).name} failed: {result.stderr.strip() or result.stdout.strip()}")

    def start(self) -> "TemporaryPostgres":
        self._run(self.bin / "initdb", "-D", self.data, "-U", self.superuser, "--auth=trust", "-E", "UTF8",
                  "--no-sync")
        options = (f"-c listen_addresses=127.0.0.1 -c port={self.port} -c unix_socket_directories='{self.folder}' "
                   f"-c fsync=off -c full_page_writes=off -c max_connections=50")
        self._run(self.bin / "pg_ctl", "-D", self.data, "-l", self.folder / "server.log", "-o", options,
                  "-w", "-t", "60", "start")
        return self

    def stop(self) -> None:
        if (self.data / "postmaster.pid").exists():
            try:
                self._run(self.bin / "pg_ctl", "-D", self.data, "-m", "immediate", "-w", "stop")
            except RuntimeError:
                pass
        shutil.rmtree(self.folder, ignore_errors=True)

    def url(self, database: str = "postgres") -> str:
        return f"postgresql://{self.superuser}@127.0.0.1:{self.port}/{database}"

    def create_database(self, name: str, template: str | None = None) -> str:
        import psycopg

        with psycopg.connect(self.url(), autocommit=True) as connection:
            clause = f" TEMPLATE {template}" if template else ""
            connection.execute(f'CREATE DATABASE "{name}"{clause}')
        return self.url(name)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def write_session_folder(path: str | Path, *, task: dict | None = None, mode: str = "assist",
                         duration_s: float = 10.0, rate_hz: float = 100.0, seed: int = 0,
                         started_at: datetime | None = None, amplitude_m: float = 0.2,
                         metadata_extra: dict | None = None, block: int = 100,
                         extra_signals: dict[str, np.ndarray] | None = None) -> Path:
    """A session folder as `studio.recording` writes one: metadata.json and signals.mcap.

    The hand moves along a reach (`amplitude_m` along x with a sideways arc); the robot's force is a
    spring towards the target; `extra_signals` adds more, each (n, D) with
    n = duration_s * rate_hz + 1. Signals are MCAP messages of JSON sample blocks, times absolute (s).
    """
    from mcap.writer import Writer

    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    started_at = started_at or datetime(2026, 3, 14, 9, 30, tzinfo=timezone.utc) + timedelta(days=seed)
    t0 = started_at.timestamp()
    n = int(duration_s * rate_hz) + 1
    t = np.linspace(0.0, duration_s, n)
    phase = 0.5 - 0.5 * np.cos(2 * np.pi * t / min(duration_s, 5.0))
    position = np.column_stack([amplitude_m * phase, 0.05 * np.sin(np.pi * phase), 0.01 * phase])
    position += 0.001 * rng.standard_normal(position.shape)
    force = -50.0 * (position - [amplitude_m, 0.0, 0.0])
    task = task or {"schema": "rehab-studio.task", "version": 1,
                    "metadata": {"name": "Reach to shelf", "author": "", "purpose": "ADL", "notes": ""},
                    "objects": [], "goals": []}
    metadata = {"format": "rehab-studio.session", "version": 1, "task": task, "mode": mode,
                "started_at": started_at.isoformat(), "parameters": {"admittance": {"mass_kg": 2.0}},
                "units": {"patient.position": "m", "robot.force": "N"},
                "metrics": {"repetitions": 2, "coverage": 0.8, "mean_speed_m_per_s": float(
                    np.mean(np.linalg.norm(np.diff(position, axis=0), axis=1)) * rate_hz)},
                **(metadata_extra or {})}
    (path / "metadata.json").write_text(json.dumps(metadata, indent=2), encoding="utf-8")
    with open(path / "signals.mcap", "wb") as stream:
        writer = Writer(stream, chunk_size=64 * 1024)  # small chunks: a killed writer loses little
        writer.start()
        schema = writer.register_schema("rehab-studio.samples", "jsonschema", b"{}")
        streams = {"patient.position": position, "robot.force": force, **(extra_signals or {})}
        for name, values in streams.items():
            channel = writer.register_channel(name, "json", schema)
            for i in range(0, n, block):
                stamp = int((t0 + t[i]) * 1e9)
                data = json.dumps({"t": (t0 + t[i:i + block]).tolist(), "values": values[i:i + block].tolist()})
                writer.add_message(channel, log_time=stamp, data=data.encode(), publish_time=stamp)
        writer.finish()
    return path
