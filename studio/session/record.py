"""A session's recording: every tick's signals into the shared-memory ring of `studio.recording`
(the recorder process writes the MCAP), the mode, goal progress and faults as events.

Signal names are what `rehab-studio learn` and `compare` read (base frame, SI):

    robot.tool_position, robot.tool_velocity (3)   the tool's working point
    robot.q (7)                                    joint angles
    robot.command_velocity (3)                     the linear velocity sent (after safety)
    sensor.force, sensor.torque (3 each)           the raw F/T load, sensor frame
    hand.force (3)                                 the processed hand force (bias, tool gravity removed), base axes
    contact.force (3)                              what the virtual task rendered at the tool
    patient.position, patient.velocity (3)         the patient's hand (the handle)
    patient.force, therapist.force (3)             the virtual humans' own forces (NaN with real people)
    therapist.position (3)                         the therapist's end (bar pivot, drawer handle, harness)
    assist.force (3)                               the learnt model's force at the handle
    goal.progress (1), safety.hold (1), loop.lateness (1)
    markers.position (9), markers.visible (3)      arm markers hand, elbow, shoulder (world frame), held
    markers.time (1), markers.rejected (1)         between samples; the sample's time (studio.session.markers)
    master.*, teleop.* (telerobotic demonstrations) the master device and the teleoperation (studio.session.telerobot)
"""
from __future__ import annotations

import numpy as np

from .markers import MARKER_SIGNALS, MARKER_WIDTH

SIGNALS = (
    ("robot.tool_position", 3, "m"), ("robot.tool_velocity", 3, "m/s"), ("robot.q", 7, "rad"),
    ("robot.command_velocity", 3, "m/s"), ("sensor.force", 3, "N"), ("sensor.torque", 3, "N*m"),
    ("hand.force", 3, "N"), ("contact.force", 3, "N"), ("patient.position", 3, "m"),
    ("patient.velocity", 3, "m/s"), ("patient.force", 3, "N"), ("therapist.position", 3, "m"),
    ("therapist.force", 3, "N"), ("assist.force", 3, "N"), ("goal.progress", 1, ""), ("safety.hold", 1, ""),
    ("loop.lateness", 1, "s"),
) + MARKER_SIGNALS
_NONE = np.zeros(0)  # no values (left writeable: nothing can be written, and numba takes it faster)
PROGRESS_EVENT_STEP = 0.01  # a goal_progress event whenever a goal's progress moved this much
SUPERVISE_RATE_HZ = 10.0  # how often the session checks that its recorder process lives
SUPERVISE_OFFSET_TICKS = 7  # on ticks of its own (off the goals', markers' and progress' ticks)
PROGRESS_EVENTS_OFFSET_TICKS = 6  # the goal_progress events of a progress tick (5) are written on the next


class SessionRecorder:
    """Feeds one `studio.recording.Recording` from a `Session`: `attach` adds a 1 kHz scheduler
    task after the humans, and a 10 Hz one that replaces a recorder process that died (where this
    process owns the recording); `close(status)` ends it."""

    def __init__(self, recording, session):
        from . import _kernels
        from .world import Scenario

        self.recording, self.session = recording, session
        self.writer = recording.writer()
        self._zeros, self._nan = np.zeros(3), np.full(3, np.nan)
        self._no_markers = np.full(MARKER_WIDTH, np.nan)
        self._no_markers[-1] = 0.0
        order = [name for name, _, _ in signals(session)]
        if [n for n, _ in sorted(self.writer.columns.items(), key=lambda kv: kv[1].start)] != order:
            raise RuntimeError("recording: the ring's columns are not in SIGNALS' order")
        self._width = width = sum(n for _, n, _ in SIGNALS)  # SIGNALS; a telerobot's signals follow
        self._extra = session.telerobot.record_values if session.telerobot is not None else None
        # the slot claimed, the row packed straight into it and published, in one compiled call
        # (`_kernels.record_row`); what never changes is bound here: the ring's rows, its writer's
        # state and counters, where the therapist's position comes from (`Scenario.therapist_parts`)
        self._record = _kernels.record_row
        writer = self.writer
        self._slot, self._counters, self._rows = writer.slot_state, writer.counters, writer.rows
        if (self._extra is None) != (self._rows.shape[1] == width + 1):  # the kernel publishes rows of SIGNALS alone
            raise RuntimeError("recording: the ring's rows hold more than SIGNALS but no telerobot fills them")
        self._safety = session.loop.safety
        primary = session.primary
        self._therapist = primary.therapist_parts if primary is not None else self._no_therapist
        # the same arrays every tick where the scenario has no therapist's end (the base's zeros)
        self._therapist_fixed = self._therapist() if primary is None or (
            type(primary).therapist_parts is Scenario.therapist_parts
            and type(primary).therapist_position is Scenario.therapist_position) else None
        # and what a session fixes when it is built: its loop, tick sample, humans, markers channel
        self._loop, self._sample, self._humans = session.loop, session.sample, session.humans
        self._markers_row = session.markers.row if session.markers is not None else self._no_markers
        z, none = np.zeros(7), np.zeros(0)  # compile (or load numba's disk cache) here, not on the first tick
        for along in (none, z[:3]):
            self._record(np.array([0, 0, 2]), np.zeros(8 * 16, np.uint64)[::8], np.zeros((2, width + 1)), 0.0,
                         z[:3], z[:3], z, z[:6], z[:6], z[:3], z[:3], z[:3], z[:3], along, z[:1], z[:3], z[:3], 0.0,
                         False, 0.0, self._no_markers, width)
        self._last_progress: dict[str, float] = {}
        self._tripped = None
        self.writer.event(0.0, "mode", {"mode": session.mode})

    def attach(self) -> None:
        scheduler = self.session.loop.scheduler
        scheduler.add("record", scheduler.base_rate_hz, self.tick)
        # the progress tick's goal_progress events are encoded and written on the tick after it
        progress_hz = scheduler.rate("progress")
        scheduler.add("record_events", progress_hz, self._write_events,
                      offset_ticks=_offset(scheduler, progress_hz, PROGRESS_EVENTS_OFFSET_TICKS))
        if hasattr(self.recording, "supervise"):  # the owner's side (not a worker's ring writer)
            scheduler.add("recorder_watch", SUPERVISE_RATE_HZ, self.recording.supervise,
                          offset_ticks=_offset(scheduler, SUPERVISE_RATE_HZ, SUPERVISE_OFFSET_TICKS))

    def _write_events(self, t: float) -> None:
        self.writer.flush()

    def _no_therapist(self) -> tuple:
        return self._zeros, _NONE, _NONE  # np.zeros(3)'s values (`Session.therapist_position`)

    def tick(self, t: float) -> None:
        s, loop, sample = self.session, self._loop, self._sample
        state, sent = loop.state, loop.sent
        at, along, rail = self._therapist_fixed or self._therapist()
        if self._humans:
            patient, therapist = sample.patient_force, sample.therapist_force
        else:
            patient = therapist = self._nan
        row_markers = self._markers_row
        try:  # the ring's next slot (-1: full, the row is dropped and counted), filled and published
            i = self._record(self._slot, self._counters, self._rows, t, sample.tool_position,
                             sample.tool_velocity, state.q, sent.values, state.wrench_sensor, loop.hand_wrench,
                             loop.contact_wrench, patient, at, along, rail, therapist, sample.assist_force,
                             s.mean_progress_cached, sent.mode == "hold", s.lateness, row_markers, self._width)
        except TypeError:  # not float64 vectors and floats: as such (the kernel's signature takes nothing else)
            pieces = (sample.tool_position, sample.tool_velocity, state.q, sent.values, state.wrench_sensor,
                      loop.hand_wrench, loop.contact_wrench, patient, at, along, rail, therapist, sample.assist_force)
            i = self._record(self._slot, self._counters, self._rows, float(t),
                             *(np.asarray(p, dtype=float).reshape(-1) for p in pieces), float(s.mean_progress_cached),
                             sent.mode == "hold", float(s.lateness), np.asarray(row_markers, dtype=float).reshape(-1),
                             self._width)
        if i >= 0 and self._extra is not None:  # a telerobot's columns, then the row published
            self._extra(self._rows[i, 1 + self._width:])
            self.writer.publish()
        tripped = self._safety.tripped
        if tripped is not self._tripped:
            self._tripped = tripped
            if tripped is not None:
                self.writer.event(t, "fault", {"reason": tripped})

    def progress_events(self, t: float, scores: dict, defer: bool = False) -> None:
        """A goal_progress event for each goal whose progress moved `PROGRESS_EVENT_STEP` (or that is
        newly done) since its last event; with `defer`, written by the next "record_events" run
        (`RingWriter.defer`: the same events, order and times)."""
        put = self.writer.defer if defer else self.writer.event
        for gid, score in scores.items():
            last = self._last_progress.get(gid)
            if last is None or abs(score.progress - last) >= PROGRESS_EVENT_STEP or (score.done and last < 1.0):
                self._last_progress[gid] = score.progress
                put(t, "goal_progress", {"goal": gid, "progress": round(score.progress, 4), "done": bool(score.done)})

    def close(self, status: str):
        s = self.session
        self.writer.flush()  # a last progress tick's events
        self.progress_events(s.time, s.progress())
        if s.markers is not None:
            self.recording.event(s.time, "markers", s.markers.summary())
        self.recording.event(s.time, "end", {"status": status, "progress": {k: v.to_json() for k, v in
                                                                             s.progress().items()}})
        return self.recording.close(status)


def _offset(scheduler, rate_hz: float, phase: int) -> int:
    """The offset that puts a task of `rate_hz` added now on the ticks `phase` past its period's
    start counted from tick 0, as the session's own tasks are (added at tick 0), however late
    the recording starts."""
    period = int(round(scheduler.base_rate_hz / rate_hz))
    return (phase - scheduler.tick) % period


def signals(session) -> tuple:
    """What a session records: SIGNALS, then the master's and the teleoperation's in a
    telerobotic demonstration (`studio.session.telerobot.TELEROBOT_SIGNALS`)."""
    if getattr(session, "telerobot", None) is None:
        return SIGNALS
    from .telerobot import TELEROBOT_SIGNALS

    return SIGNALS + TELEROBOT_SIGNALS


def start(folder, session, parameters: dict):
    """Start recording `session` into `folder` (new or empty) with its task, hash and parameters."""
    import studio
    from studio.recording import start_recording
    from studio.recording.folder import task_hash

    document = session.task.to_json()
    metadata = {"task": document, "task_hash": task_hash(document),
                "markers": session.markers.describe() if session.markers is not None else None,
                "software": {"rehab-studio": getattr(studio, "__version__", "")}, "parameters": parameters}
    recording = start_recording(folder, list(signals(session)), metadata)
    recorder = SessionRecorder(recording, session)
    recorder.attach()
    session.recorder = recorder
    return recorder
