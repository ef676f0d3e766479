"""One live session's process: builds the session, runs its 1 kHz loop, obeys commands at tick
boundaries, and sends its state back at most `STATE_RATE_HZ` (the dashboard's plots never see more).

The loop never waits on the web server: commands arrive in a `multiprocessing` queue that is read
without blocking between chunks of `CHUNK_TICKS` ticks (2 ms at 1 kHz), and the state goes out
through another queue, put without blocking. The server owns the recording (`studio.recording`);
this process only writes rows and events through the recording's picklable ring writer, so a
killed worker loses at most the rows not yet drained and the server closes the folder as faulted.

Real time: a simulated session is paced by `SharedCoreClock` (sleeps, never spins: several
sessions share the cores); a udp robot's by the spinning `realtime.realtime_clock`. A session the
manager admitted (`spec["realtime_priority"]`) runs at SCHED_FIFO on every core but the spare one,
and gives the priority back if it still falls `OVERLOAD_S` behind. A difficulty change is built
and swapped in between two ticks, the session's clock standing still meanwhile.

Messages out, (session id, dict): {"kind": "built", "levels": ..., "assist": bool, "markers": the
arm markers' description for the recording's metadata, or None} once the session is built,
{"kind": "failed", "error": message} when it cannot be, {"kind": "state", ...} while it runs,
{"kind": "ack", "change": ...} for each command applied, {"kind": "ended", "status": ...}.
"""
from __future__ import annotations

import os
import queue
import time

import numpy as np

from haptics.safety import LimitSet
from studio.session.assist import check_level
from studio.session.difficulty import active_level, levels_of, set_difficulty

RT_SPARE_CORES = 1  # cores a real-time session leaves to the server, the recorders and the rest

CHUNK_TICKS = 2
OVERLOAD_S = 0.1  # a prioritised session this late cannot keep up: it gives its priority back
STATE_RATE_HZ = 30.0
FAST_NICENESS = 10


class _RingRecording:
    """What `studio.session.record.SessionRecorder` needs of a recording, on the worker's side of
    the ring: the writer and its events. The server, which owns the recording, closes it."""

    def __init__(self, writer):
        self._writer = writer
        self.width = max(sl.stop for sl in writer.columns.values())

    def writer(self):
        return self._writer

    def event(self, t: float, kind: str, payload: dict | None = None) -> bool:
        return self._writer.event(t, kind, payload or {})

    def close(self, status: str):
        return None


def build_live(spec: dict):
    """The `studio.session.Session` for a spec (see `studio.dashboard.live.SessionSpec.to_worker`),
    its assistance at 1 in assist mode and 0 in the others. Raises ValueError/RuntimeError/OSError
    with a clear message."""
    from tasks.document import Task

    import studio.session as session_api
    from studio.session.assist import load_checked_model

    task = Task.from_json(spec["task"])
    if spec.get("difficulty"):
        from tasks.editing import TaskEditor

        editor = TaskEditor(task)
        editor.set_active_difficulty(spec["difficulty"])  # an unknown level is refused, naming it
        task = editor.task
    model = load_checked_model(spec["model_path"], task) if spec.get("model_path") else None
    build_mode = "assist" if model is not None else spec["mode"]
    if spec["mode"] == "assist" and model is None:
        raise ValueError("model: the assist mode needs a learnt model (learn one from good demonstrations)")
    controller = tuple(spec["controller"]) if spec.get("controller") else None
    limits = spec.get("patient_limits")
    session = session_api.build(task, robot=spec["robot"], mode=build_mode, model=model,
                                human="virtual" if spec["robot"] == "sim" else None, seed=spec.get("seed", 0),
                                controller=controller, key_file=spec.get("key_file"), approach=spec.get("approach", False),
                                patient_limits=LimitSet(**limits, source="patient") if limits else None)
    session.mode = spec["mode"]
    if session.assist is not None:
        session.assist.level = 1.0 if spec["mode"] == "assist" else 0.0
    return session


class SharedCoreClock:
    """Paces a simulated session against the wall clock when several share the machine's cores:
    it sleeps (never spins) to the slot of the first tick of each chunk, then runs the chunk's
    ticks back to back. `wait(first)` before each tick returns how late it started (s, >= 0).

    `realtime.realtime_clock` spins the last 0.2 ms before every tick: right for one loop on its
    own core, but N sessions on 2 cores would burn up to N x 0.2 ms of CPU per millisecond
    spinning, more than their ticks cost. A simulated robot is not hurt by a tick computed up to
    a chunk early; a real (udp) robot keeps the spinning clock, a tick per slot."""

    def __init__(self, dt: float):
        self.dt, self.start, self.i = dt, time.perf_counter(), 0

    def wait(self, first: bool) -> float:
        target = self.start + self.i * self.dt
        self.i += 1
        ahead = target - time.perf_counter()
        if first and ahead > 0:
            time.sleep(ahead)
        return max(0.0, time.perf_counter() - target)


def state_of(session, status: str, assistance: float) -> dict:
    loop = session.loop
    scores = session.progress()
    hand = np.asarray(loop.hand_wrench[:3], float)
    return {"kind": "state", "status": status, "t": round(session.time, 4), "mode": session.mode,
            "progress": {gid: round(float(s.progress), 4) for gid, s in scores.items()},
            "mean_progress": round(float(np.mean([s.progress for s in scores.values()])) if scores else 0.0, 4),
            "force_n": round(float(np.linalg.norm(hand)), 3),
            "assist_force_n": round(float(np.linalg.norm(session.sample.assist_force)), 3),
            "assistance": assistance, "difficulty": active_level(session.task), "safety": loop.safety.tripped,
            "hold": loop.sent.mode == "hold", "lateness_s": round(float(session.lateness), 6),
            "wall": time.time()}


class _Worker:
    def __init__(self, sid: str, session, spec: dict, outbox):
        self.sid, self.session, self.spec, self.out = sid, session, spec, outbox
        self.status = "ready"
        self.assistance = 1.0 if spec["mode"] == "assist" else 0.0
        self.clock = None
        self.seconds = float(spec["seconds"])
        self.realtime = bool(spec.get("realtime"))
        self.recorder = None
        self.estop_at = None  # (asked, received by the server) wall times of an e-stop
        self.priority = "normal"  # "fifo" while the process runs at real-time priority
        self.priority_note = None
        self.cpu_start = time.process_time()  # what the process costs per tick (the load it puts on a core)

    def send(self, message: dict) -> None:
        try:
            self.out.put_nowait((self.sid, message))
        except queue.Full:  # the server is behind: a state is dropped, never waited for
            pass

    def event(self, kind: str, payload: dict) -> None:
        if self.recorder is not None:
            self.recorder.writer.event(self.session.time, kind, payload)

    # --- commands, at a tick boundary ----------------------------------------------------------
    def apply(self, command: dict) -> None:
        kind, value = command["kind"], command.get("value")
        s = self.session
        error = None
        if kind == "record":
            from studio.session.record import SessionRecorder

            self.recorder = SessionRecorder(_RingRecording(value), s)
            self.recorder.attach()
            s.recorder = self.recorder
            if self.priority_note is not None:
                self.event("realtime", self.priority_note)
            return
        if kind == "start":
            if self.status in ("ready", "paused"):
                self.status, self.clock = "running", None
        elif kind == "pause":
            if self.status == "running":
                self.status = "paused"
                self._hold()
        elif kind == "stop":
            s.stop("stopped by " + str(command.get("by", "therapist")))
            self.status = "stopped"
        elif kind == "estop":
            s.estop()
            self.estop_at = (command.get("wall", time.time()), command.get("received_wall"))
            self.status = "e-stopped"
            self._hold_ticks()
        elif kind == "mode":
            if value not in ("practice", "demonstrate", "assist", "unassisted"):
                error = "mode: must be practice, demonstrate, assist or unassisted"
            elif value == "assist" and s.assist is None:
                error = "mode: assist needs a learnt model; this session was started without one"
            else:
                s.mode = value
                if s.assist is not None:
                    s.set_assistance(self.assistance if value == "assist" else 0.0)
        elif kind == "assistance":
            try:
                level = check_level(value)
                if s.assist is None:
                    raise ValueError("assistance: this session has no learnt model to scale")
                if s.mode == "assist":
                    s.set_assistance(level)
                self.assistance = level
            except ValueError as exc:
                error = str(exc)
        elif kind == "difficulty":
            applied = self._difficulty(value)
            if isinstance(applied, str):
                error = applied
            else:
                self._ack(command, None, max_force_n=applied["max_force_n"])
                return
        else:
            error = f"command: unknown {kind!r}"
        self._ack(command, error)

    def _difficulty(self, level):
        """Change the level between ticks; the change (dict) or why not (str). Building it (a task
        compile, tens of ms) holds the GIL in C, so it is not done beside the loop: the session's
        time stands still meanwhile and the real-time clock starts again after it (the build is
        not lateness). A real robot would run on its last command meanwhile: it must be paused."""
        if self.spec["robot"] != "sim" and self.status == "running":
            return "difficulty: pause the session first (a real robot holds while the new level is built)"
        try:
            return set_difficulty(self.session, level)
        except Exception as exc:  # a refusal (SessionError names the level or the limits), or a failed build
            return str(exc) or type(exc).__name__
        finally:
            self.clock = None

    def _ack(self, command: dict, error: str | None, **applied) -> None:
        change = {k: command.get(k) for k in ("kind", "value", "by", "change_id")}
        change["t"] = round(self.session.time, 4)
        change.update(applied)
        if error is not None:
            change["error"] = error
        self.event("command", change)
        self.send({"kind": "ack", "change": change})

    def _hold(self) -> None:
        from haptics.drivers.base import Command

        try:
            self.session.loop.driver.send(Command.hold())
        except (OSError, RuntimeError):
            pass

    def _hold_ticks(self) -> None:
        """Tick until the safety monitor's hold has gone to the robot (one command tick); then the
        state it holds in goes out before the hold's confirmation, which the server shows at once
        (with the state before these ticks, it would show a time that then moved on)."""
        loop = self.session.loop
        for _ in range(5):
            self.session.step()
            if loop.sent.mode == "hold":
                break
        self.send(state_of(self.session, self.status, self.assistance))
        clicked, received = self.estop_at
        self.send({"kind": "held", "estop_wall": clicked, "received_wall": received, "held_wall": time.time(),
                   "hold": loop.sent.mode == "hold", "t": self.session.time})

    # --- the loop ------------------------------------------------------------------------------
    def run(self, inbox) -> None:
        s, last_state, last_status = self.session, 0.0, None
        period = 1.0 / STATE_RATE_HZ
        while True:
            try:
                while True:
                    command = inbox.get_nowait()
                    if command["kind"] == "quit":
                        return
                    self.apply(command)
            except queue.Empty:
                pass
            if self.status == "running":
                if self.realtime and self.clock is None:  # the start, or going on after a pause
                    s.loop.resume()  # a real robot's link asked afresh before ticks are paced again
                    self.clock = SharedCoreClock(s.loop.dt) if self.spec["robot"] == "sim" else s.pacing_clock()
                clock, shared = self.clock, isinstance(self.clock, SharedCoreClock)
                for k in range(CHUNK_TICKS):
                    if s.loop.stop_reason is not None:  # the link lost (or not answering a resume): no more ticks
                        break
                    if clock is not None:
                        s.note_lateness(clock.wait(k == 0) if shared else clock.wait(), 0 if shared else clock.missed)
                    s.step()
                if s.loop.stop_reason is not None:
                    self.status = "faulted"
                    self.event("fault", {"reason": "driver_lost", "detail": s.loop.stop_reason})
                elif s.time >= self.seconds - 1e-9:
                    self.status = "completed"
            else:
                try:  # idle: wait for a command, a little
                    command = inbox.get(timeout=0.01)
                    if command["kind"] == "quit":
                        return
                    self.apply(command)
                except queue.Empty:
                    pass
            now = time.monotonic()
            if now - last_state >= period or self.status != last_status:  # at most 30 Hz, and every change
                last_state, last_status = now, self.status
                self.send(state_of(s, self.status, self.assistance))
                if self.priority == "fifo" and s.lateness > OVERLOAD_S:
                    self._demote()
                if not _alive(self.spec.get("server_pid")):  # nobody watches any more: stop safe
                    s.stop("the dashboard server is gone")
                    self.status = "stopped"
            if self.status in ("completed", "stopped", "faulted"):
                self.finish()
                return

    def prioritise(self) -> None:
        """Real-time priority for this session's process, where the manager admitted it."""
        from studio.session import realtime

        cpus = sorted(os.sched_getaffinity(0))
        notes = realtime.prepare()
        if len(cpus) > RT_SPARE_CORES:  # every core but the spare ones (the server's), not just the last
            os.sched_setaffinity(0, set(cpus[RT_SPARE_CORES:]))
        self.priority = "normal" if any("SCHED_FIFO" in n for n in notes) else "fifo"
        self.priority_note = {"priority": self.priority, "notes": notes}  # recorded once the recording is attached

    def _demote(self) -> None:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        self.priority = "demoted"
        self.event("realtime", {"priority": "demoted", "lateness_s": self.session.lateness})

    def finish(self) -> None:
        s = self.session
        if self.recorder is not None:
            self.recorder.progress_events(s.time, s.progress())
            lateness = s.lateness_report()
            if lateness is not None:
                self.event("lateness", lateness)
        ticks = max(1, s.loop.scheduler.tick)
        self.send({"kind": "ended", "status": self.status, "t": s.time,
                   "progress": {k: v.to_json() for k, v in s.progress().items()},
                   "lateness": s.lateness_report(), "safety": s.loop.safety.tripped,
                   "cpu_per_tick_s": (time.process_time() - self.cpu_start) / ticks, "priority": self.priority})


def worker_main(sid: str, spec: dict, inbox, outbox) -> None:
    """The process entry point: build, report, run until stopped or done."""
    import gc

    if not spec.get("realtime"):  # a fast (simulated-time) run is a batch job: the server and the
        os.nice(FAST_NICENESS)    # real-time loops go first
    try:
        session = build_live(spec)
    except (ValueError, RuntimeError, OSError, KeyError, TimeoutError) as exc:
        outbox.put((sid, {"kind": "failed", "error": _message(exc, spec)}))
        return
    levels = levels_of(session.task.data)
    markers = session.markers.describe() if session.markers is not None else None
    outbox.put((sid, {"kind": "built", "levels": levels, "assist": session.assist is not None,
                      "goals": list(session.scenarios), "markers": markers}))
    gc.collect()
    gc.freeze()  # the loop's garbage is short-lived; an old-generation sweep mid-run costs milliseconds
    worker = _Worker(sid, session, spec, outbox)
    if spec.get("realtime_priority"):
        worker.prioritise()
    try:
        worker.run(inbox)
    finally:
        session.close()


def _alive(pid) -> bool:
    if pid is None:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _message(exc: BaseException, spec: dict) -> str:
    """What the start's failure tells the therapist: a udp link that did not answer (or failed) is
    the controller unreachable; anything else (a task refused as it is, a bad key file, a model)
    says what it says."""
    from haptics.drivers.base import DriverLost

    text = str(exc).strip() or type(exc).__name__
    if spec.get("robot") == "udp" and isinstance(exc, (TimeoutError, OSError, DriverLost)):
        host, port = (spec.get("controller") or ("?", "?"))
        return f"robot: the udp controller at {host}:{port} is unreachable ({text}); nothing was started"
    return text
