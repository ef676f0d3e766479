"""Crash-safe session recording: a shared-memory ring, a recorder process, the session folder,
reading it back and exporting it (CSV, Rerun, LeRobot).

    from studio.recording import SignalSpec, start_recording, open_session

    signals = [SignalSpec("robot.position", 3, "m"), SignalSpec("sensor.wrench", 6, "N"),
               SignalSpec("loop.lateness", 1, "s")]
    recording = start_recording("sessions/s1", signals, {"task": task.to_json(), "parameters": {...}})
    writer = recording.writer()          # picklable: hand it to the 1 kHz loop process
    # in the loop, each tick (never blocks, never touches the disk):
    writer.write(t, row)                 # row: (recording.width,) float64, signals in the order given;
                                         #   writer.columns[name] is each signal's slice of the row
    writer.event(t, "mode", {"mode": "assist"})             # mode changes, goal progress, faults, commands
    writer.event(t, "goal_progress", {"goal": "g1", "progress": 0.4})
    # in the owning process:
    recording.event(t, "fault", {"reason": "loop process lost"})
    recording.supervise(t)               # now and then (cheap): a recorder process that died is
                                         #   replaced; it goes on from the ring into signals.N.mcap
    summary = recording.close("completed", details={"lateness_s": {"p99": 4e-5}})
                                             # or "interrupted" / "faulted" -> RecordingSummary
                                             #   (ticks, dropped, events, bytes, closed_cleanly, details)
    session = open_session("sessions/s1")    # cleanly closed or killed (MCAP without footer), all segments
    t, position = session.signal("robot.position")   # (N,), (N, 3)
    session.metadata, session.units, session.status, session.details, session.events("fault")

Storage: every signal is stored as float64 unless its spec says `dtype="float32"` (half the disk;
float64 samples hardly compress, so ~0.5 MB/s at 1 kHz holds ~55 float64 values a tick).

`RingWriter.write` returns False (and counts the row in `dropped`) when the recorder is behind and
the ring full; `RingWriter.event` likewise. An event payload is a JSON dict of at most ~2 KB.
Event kinds used by the session runtime: `mode` {mode}, `goal_progress` {goal, progress}, `fault`
{...}, `command` {...}; any other kind is kept too. The event tables are documented in
`studio.recording.folder`, the MCAP encoding in `studio.recording.signals`.

Modules: `ring` (the shared-memory rings), `recorder` (the process), `record` (start and close),
`folder` (files, metadata, events database), `signals` (specs, MCAP channels), `reading`
(`open_session`), `exports` (CSV, Rerun, LeRobot; `rehab-studio export` and `view`).
"""

from studio.recording.reading import Event, Session, SessionError, open_session
from studio.recording.record import Recording, RecordingSummary, start_recording
from studio.recording.ring import RingWriter
from studio.recording.signals import SignalSpec

__all__ = ["Event", "Recording", "RecordingSummary", "RingWriter", "Session", "SessionError", "SignalSpec",
           "open_session", "start_recording"]
