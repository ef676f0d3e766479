"""The live sessions of the dashboard: one worker process per session (`live_worker`), commands in,
decimated state out, the recordings owned here so that a worker that dies loses nothing recorded.

    manager = LiveManager("sessions", on_ended=index_in_clinic)
    live = manager.start(SessionSpec(task=document, task_name="drawer", patient_id=1), started_by="ann")
    manager.command(live.id, "estop", by="ann")          # takes effect at the worker's next tick boundary
    manager.snapshot()                                   # [{id, status, state, changes, ...}]
    manager.close()

Statuses: building -> ready -> running <-> paused -> completed | stopped | faulted; e-stopped (the
robot holds; only `stop` is taken, and the session ends as e-stopped);
failed (could not be built: `error` says why); died (the worker process ended unasked: marked, its
recording closed as faulted with a `fault` event, the others unaffected).
"""
from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import queue
import secrets
import statistics
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from studio.dashboard.live_worker import RT_SPARE_CORES, worker_main

RECORDING_STATUS = {"completed": "completed", "stopped": "interrupted", "e-stopped": "interrupted",
                    "faulted": "faulted", "died": "faulted"}
CHANGES_KEPT = 20
READ_IDLE_S = 0.002  # the reader's nap when no worker had anything to say
EXIT_GRACE_S = 1.0  # a process gone this long without its "ended" message has died
PRELOAD = ["studio.dashboard.live_worker", "studio.session", "studio.session.record", "tasks.compile",
           "tasks.goals", "haptics.robot", "lfd"]
# real-time priority (SCHED_FIFO, pinned to the last core, `studio.session.realtime.prepare`) for as
# many real-time sessions as fit in the cores but RT_SPARE_CORES (left to the server, the recorders
# and the rest; the worker pins itself off them) at their measured CPU per tick; the others run at
# normal priority
RT_CORE_SHARE = 0.7  # of the prioritised cores: a core run fuller than this wakes its sessions late
DEFAULT_TICK_CPU_S = 300e-6  # a session tick with recording on this class of machine, until measured here
CONTROLS = ("start", "pause", "stop", "estop", "mode", "assistance", "difficulty")


@dataclass
class SessionSpec:
    """What to start: a task document for a patient, on a robot, in a mode, for `seconds` of session
    time (fast: simulated time as fast as the machine goes; `realtime`: paced at 1 kHz)."""

    task: dict
    task_name: str
    patient_id: int
    robot: str = "sim"
    mode: str = "practice"
    seconds: float = 60.0
    realtime: bool = False
    seed: int = 0
    model_id: int | None = None
    model_path: str | None = None
    controller: tuple[str, int] | None = None
    key_file: str | None = None
    approach: bool = False  # udp: the arm brought to a held start first (`studio.session.approach`)
    difficulty: str | None = None
    patient_limits: dict | None = None  # the therapist's limits for the patient (haptics.safety.LimitSet fields)
    autostart: bool = True
    realtime_priority: bool = False  # set by the manager (admission), not by the caller

    def to_worker(self) -> dict:
        return asdict(self)


@dataclass
class LiveSession:
    id: str
    spec: SessionSpec
    folder: Path
    started_by: str
    status: str = "building"
    error: str | None = None
    state: dict = field(default_factory=dict)
    changes: list = field(default_factory=list)  # the last applied (or refused) changes, newest last
    held: dict | None = None  # the e-stop's timing: {estop_wall, held_wall} (s since the epoch)
    outcome: dict | None = None  # the worker's last word: goal scores, real-time lateness
    goals: list = field(default_factory=list)
    levels: list = field(default_factory=list)  # the task's difficulty levels (the worker says once built)
    markers: dict | None = None  # the arm markers' description for the recording (the worker says once built)
    has_model: bool = False
    clinic_session_id: int | None = None
    process: object = field(default=None, repr=False)
    inbox: object = field(default=None, repr=False)
    outbox: object = field(default=None, repr=False)
    recording: object = field(default=None, repr=False)
    ended: bool = False  # the worker has ended (or failed, or died): it takes no more commands
    ended_handled: bool = field(default=False, repr=False)
    gone_at: float | None = field(default=None, repr=False)  # when its process was first seen gone

    def public(self) -> dict:
        spec = self.spec
        return {"id": self.id, "task": spec.task_name, "patient_id": spec.patient_id, "robot": spec.robot,
                "mode": self.state.get("mode", spec.mode), "seconds": spec.seconds, "realtime": spec.realtime,
                "status": self.status, "error": self.error, "state": self.state, "changes": self.changes[-5:],
                "held": self.held, "goals": self.goals, "levels": self.levels, "has_model": self.has_model, "model_id": spec.model_id,
                "folder": str(self.folder), "started_by": self.started_by,
                "clinic_session_id": self.clinic_session_id, "ended": self.ended,
                "outcome": self.outcome}


class LiveManager:
    """Starts and watches the workers. `on_ended(live)` runs (in a thread) once a session's
    recording is closed; `on_change` is a threading.Condition notified on every update."""

    def __init__(self, sessions_dir, on_ended=None):
        self.sessions_dir = Path(sessions_dir)
        self.on_ended = on_ended
        # forkserver: the server has threads (a plain fork could inherit a held lock), and children
        # forked from a warm server skip the seconds of importing mujoco, pinocchio and the session
        self._ctx = mp.get_context("forkserver")
        self._ctx.set_forkserver_preload(PRELOAD)
        self.sessions: dict[str, LiveSession] = {}
        self.lock = threading.RLock()
        self.version = 0
        self.changed = threading.Condition(self.lock)
        self._numbers = itertools.count(1)
        self._closing = False
        self._reader = threading.Thread(target=self._read, name="live-sessions", daemon=True)
        self._reader.start()

    # --- commands from the web side ------------------------------------------------------------
    def start(self, spec: SessionSpec, started_by: str) -> LiveSession:
        sid = f"L{next(self._numbers)}-{secrets.token_hex(3)}"
        if spec.realtime:
            spec.realtime_priority = self._admit_realtime()
        folder = self.sessions_dir / f"{time.strftime('%Y%m%d-%H%M%S')}-{sid}"
        live = LiveSession(sid, spec, folder, started_by)
        # a queue each way per worker: a worker killed while it holds a shared queue's lock would
        # block every other worker's messages
        live.inbox, live.outbox = self._ctx.Queue(), self._ctx.Queue()
        live.process = self._ctx.Process(target=worker_main, args=(sid, {**spec.to_worker(), "server_pid": os.getpid()},
                                                                   live.inbox, live.outbox),
                                         name=f"session-{sid}", daemon=True)
        live.process.start()  # before it is listed: the liveness check takes an unstarted process for dead
        with self.lock:
            self.sessions[sid] = live
            self._bump()
        return live

    def _admit_realtime(self) -> bool:
        """Whether one more real-time session fits at real-time priority: the prioritised sessions'
        CPU at 1 kHz (the median CPU per tick of the real-time sessions measured here so far) within
        RT_CORE_SHARE of the cores but the spare."""
        with self.lock:
            measured = [s.outcome.get("cpu_per_tick_s") or 0.0 for s in self.sessions.values()
                        if s.outcome and s.spec.realtime]
            running = sum(1 for s in self.sessions.values() if s.spec.realtime_priority and not s.ended)
        cost = float(statistics.median(measured)) if measured else DEFAULT_TICK_CPU_S
        return (running + 1) * cost * 1000.0 <= RT_CORE_SHARE * ((os.cpu_count() or 1) - RT_SPARE_CORES)

    def command(self, sid: str, kind: str, value=None, by: str = "", client_wall: float | None = None) -> dict:
        """Queue a control for session `sid`; returns the change as queued (its `change_id`)."""
        live = self.get(sid)
        if kind not in CONTROLS:
            raise ValueError(f"command: must be one of {', '.join(CONTROLS)}, got {kind!r}")
        if live.ended:
            raise ValueError(f"session {sid}: already {live.status}; it takes no more commands")
        if live.status == "e-stopped" and kind != "stop":
            raise ValueError(f"session {sid}: e-stopped; the robot holds until the session is stopped")
        received = time.time()
        change = {"kind": kind, "value": value, "by": by, "change_id": secrets.token_hex(4),
                  "wall": received if client_wall is None else float(client_wall), "received_wall": received}
        live.inbox.put(change)
        return change

    def stop_all(self, by: str) -> list[str]:
        stopped = []
        for live in list(self.sessions.values()):
            if not live.ended and live.status != "building":
                self.command(live.id, "stop", by=by)
                stopped.append(live.id)
        return stopped

    def get(self, sid: str) -> LiveSession:
        live = self.sessions.get(sid)
        if live is None:
            raise KeyError(f"session: no live session {sid!r}")
        return live

    def snapshot(self, patient_id: int | None = None) -> list[dict]:
        with self.lock:
            return [s.public() for s in self.sessions.values() if patient_id is None or s.spec.patient_id == patient_id]

    def wait_change(self, version: int, timeout: float) -> int:
        with self.changed:
            if self.version == version:
                self.changed.wait(timeout)
            return self.version

    def close(self, timeout: float = 20.0) -> None:
        """Stop every session, wait for the recordings to close, end the workers."""
        self.stop_all("server shutdown")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(not s.ended_handled and s.status != "failed"
                                                  for s in self.sessions.values()):
            time.sleep(0.05)
        self._closing = True
        self._reader.join(timeout=1.0)
        for live in self.sessions.values():
            if live.process is not None and live.process.is_alive():
                live.process.terminate()
            for q in (live.inbox, live.outbox):
                if q is not None:  # never wait on a dead reader's full pipe
                    q.cancel_join_thread()
                    q.close()

    # --- the reader thread -------------------------------------------------------------------
    def _bump(self) -> None:
        self.version += 1
        self.changed.notify_all()

    def _read(self) -> None:
        last_check = 0.0
        while not self._closing:
            got = False
            for live in list(self.sessions.values()):
                if live.outbox is None or live.status == "died":
                    continue
                try:
                    while True:  # messages are small: one atomic pipe write each, never half-read
                        sid, message = live.outbox.get_nowait()
                        self._handle(sid, message)
                        got = True
                except queue.Empty:
                    pass
                except (EOFError, OSError):
                    live.outbox = None
            if not got:
                time.sleep(READ_IDLE_S)
            now = time.monotonic()
            if now - last_check > 0.1:
                last_check = now
                self._check_alive()

    def _handle(self, sid: str, message: dict) -> None:
        live = self.sessions.get(sid)
        if live is None:
            return
        kind = message["kind"]
        with self.lock:
            if kind == "state":
                live.state = message
                if not live.ended:
                    live.status = message["status"]
            elif kind == "ack":
                live.changes.append(message["change"])
                del live.changes[:-CHANGES_KEPT]
            elif kind == "held":  # comes before the worker's next state says so
                live.held = message
                if not live.ended:
                    live.status = "e-stopped"
            elif kind == "built":
                live.status, live.goals, live.has_model = "ready", message["goals"], message["assist"]
                live.levels = message.get("levels", [])
                live.markers = message.get("markers")
                threading.Thread(target=self._begin_recording, args=(live,), daemon=True).start()
            elif kind == "failed":
                live.status, live.error, live.ended = "failed", message["error"], True
            elif kind == "ended":
                status = message["status"]
                live.status = "e-stopped" if status == "stopped" and live.held is not None else status
                live.ended, live.outcome = True, {k: message.get(k) for k in ("progress", "lateness", "t", "safety",
                                                                             "cpu_per_tick_s", "priority")}
                threading.Thread(target=self._end_recording, args=(live, None), daemon=True).start()
            self._bump()

    def _check_alive(self) -> None:
        now = time.monotonic()
        for live in list(self.sessions.values()):
            if live.recording is not None and not live.ended:  # (ended: its close has begun, in a thread)
                live.recording.supervise(live.state.get("t"))  # a recorder that died is replaced
            proc = live.process
            if proc is None or proc.is_alive() or live.ended:
                continue
            # its last messages may still be in the pipe: it died only if none says it ended
            live.gone_at = live.gone_at or now
            if now - live.gone_at < EXIT_GRACE_S:
                continue
            with self.lock:  # gone without saying "ended" or "failed": it died
                live.status, live.ended = "died", True
                live.error = f"the session's process ended unexpectedly (exit code {proc.exitcode}); what was " \
                             f"recorded until then is kept"
                self._bump()
            threading.Thread(target=self._end_recording, args=(live, proc.exitcode), daemon=True).start()

    def _begin_recording(self, live: LiveSession) -> None:
        from studio.session.record import SIGNALS

        import studio
        from studio.recording import start_recording
        from studio.recording.folder import task_hash

        spec = live.spec
        metadata = {"task": spec.task, "task_hash": task_hash(spec.task), "mode": spec.mode, "markers": live.markers,
                    "software": {"rehab-studio": getattr(studio, "__version__", "")},
                    "parameters": {"mode": spec.mode, "robot": spec.robot, "seconds": spec.seconds,
                                   "realtime": spec.realtime, "seed": spec.seed, "model_id": spec.model_id,
                                   "patient_id": spec.patient_id, "started_by": live.started_by,
                                   "difficulty": spec.difficulty}}
        try:
            live.recording = start_recording(live.folder, list(SIGNALS), metadata)
        except (OSError, ValueError, RuntimeError) as exc:
            with self.lock:
                live.status, live.ended = "failed", True
                live.error = f"recording: could not start ({exc}); the session was not run"
                self._bump()
            live.inbox.put({"kind": "quit"})
            return
        live.inbox.put({"kind": "record", "value": live.recording.writer()})
        if spec.autostart:
            self.command(live.id, "start", by=live.started_by)

    def _end_recording(self, live: LiveSession, exitcode: int | None) -> None:
        with self.lock:
            if live.ended_handled:
                return
            live.ended_handled = True
        recording = live.recording
        if recording is not None:
            if exitcode is not None:
                recording.event(live.state.get("t", 0.0), "fault", {"reason": "loop process lost",
                                                                    "exit_code": exitcode})
            try:
                recording.close(RECORDING_STATUS.get(live.status, "faulted"),
                                details={"status": live.status, "error": live.error})
            except (OSError, RuntimeError, ValueError) as exc:
                live.error = f"{live.error or ''} recording close: {exc}".strip()
        if live.process is not None:
            live.process.join(timeout=5.0)
        if self.on_ended is not None and recording is not None:
            try:
                self.on_ended(live)
            except Exception as exc:  # the live view shows it; the folder is kept either way
                live.error = f"{live.error or ''} indexing: {exc}".strip()
        with self.lock:
            self._bump()
