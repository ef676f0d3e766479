"""Helpers for tests and benchmarks: a throwaway PostgreSQL server and synthetic session folders.

`TemporaryPostgres` runs `initdb` and `pg_ctl` in a temporary folder, listening on 127.0.0.1 only.
`initdb` refuses to run as root (CI runs as root), so as root the server runs as the unprivileged
user `nobody` (or REHAB_STUDIO_PG_USER).
"""

from __future__ import annotations

import glob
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


def _memory_folder(min_free: int = 2 << 30) -> str | None:
    """/dev/shm when it has room: a throwaway server's files need no disk (nor its slow deletes)."""
    try:
        stats = os.statvfs("/dev/shm")
    except OSError:
        return None
    return "/dev/shm" if stats.f_bavail * stats.f_frsize >= min_free and os.access("/dev/shm", os.W_OK) else None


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
        self.folder = Path(tempfile.mkdtemp(prefix="rehab-pg-", dir=_memory_folder()))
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

    def drop_database(self, name: str) -> None:
        import psycopg

        with psycopg.connect(self.url(), autocommit=True) as connection:
            connection.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def write_session_folder(path: str | Path, *, task: dict | None = None, mode: str = "assist",
                         duration_s: float = 10.0, rate_hz: float = 100.0, seed: int = 0,
                         started_at: datetime | None = None, amplitude_m: float = 0.2,
                         metadata_extra: dict | None = None,
                         extra_signals: dict[str, np.ndarray] | None = None, goal_progress: bool = True) -> Path:
    """A synthetic session folder written with `studio.recording`'s own sinks (its MCAP encoding,
    events database and metadata), in this process and without the ring: fast and deterministic.

    The hand (`patient.position`, m) reaches `amplitude_m` along x and back with a sideways arc;
    `robot.force` (N) is a spring towards the target; `extra_signals` adds more, each (n, D) with
    n = duration_s * rate_hz + 1. Goal progress events rise to 1.
    """
    from studio.recording import SignalSpec
    from studio.recording import folder as files
    from studio.recording.recorder import EventSink, McapSink
    from studio.recording.signals import channels

    path = Path(path)
    rng = np.random.default_rng(seed)
    started_at = started_at or datetime(2026, 3, 14, 9, 30, tzinfo=timezone.utc) + timedelta(days=seed)
    n = int(round(duration_s * rate_hz)) + 1
    t = np.linspace(0.0, duration_s, n)
    phase = 0.5 - 0.5 * np.cos(2 * np.pi * t / min(duration_s, 5.0))
    position = np.column_stack([amplitude_m * phase, 0.05 * np.sin(np.pi * phase), 0.01 * phase])
    position += 0.001 * rng.standard_normal(position.shape)
    force = -50.0 * (position - [amplitude_m, 0.0, 0.0])
    streams = {"patient.position": (position, "m"), "robot.force": (force, "N")}
    streams.update({name: (np.asarray(v, dtype=float).reshape(n, -1), "") for name, v in (extra_signals or {}).items()})
    specs = [SignalSpec(name, values.shape[1], unit) for name, (values, unit) in streams.items()]
    task = task or {"schema": "rehab-studio.task", "version": 1,
                    "metadata": {"name": "Reach to shelf", "author": "", "purpose": "ADL", "notes": ""},
                    "objects": [], "goals": []}
    metadata = {"task": task, "mode": mode, "parameters": {"admittance": {"mass_kg": 2.0}},
                "metrics": {"repetitions": 2, "mean_speed_m_per_s": float(
                    np.mean(np.linalg.norm(np.diff(position, axis=0), axis=1)) * rate_hz)},
                **(metadata_extra or {})}
    files.check_new_folder(path)
    document = files.build_metadata(specs, channels(specs), metadata, started_at.isoformat(), rate_hz)
    files.make_private_dir(path)
    files.write_private_json(path / files.METADATA, document)
    sink = McapSink(path / files.SIGNALS, specs, document, chunk_seconds=0.01, compression="zstd")
    block = np.column_stack([t] + [values for values, _ in streams.values()])
    for i in range(0, n, 1000):
        sink.add(block[i:i + 1000])
    sink.finish()
    events = EventSink(path / files.EVENTS)
    events.add([(0.0, "mode", {"mode": mode})] +
               ([(float(ti), "goal_progress", {"goal": "reach", "progress": float(ti / duration_s)})
                 for ti in np.linspace(0, duration_s, 5)] if goal_progress else []))
    events.close()
    return path
