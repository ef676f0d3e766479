"""Rerun export (rerun-sdk): for looking at a session, not for keeping it (the archive is the MCAP).

Entities: `signals/<group>/<name>` Scalars on the `session_time` timeline (one series per
component, named as in the CSV header); `world/<name>` a moving point for each 3-wide `*.position`
signal; `events/<kind>` text logs; `world/scene/<geom>` the task's scene at its initial state,
as static meshes, when the metadata holds a task that compiles.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from studio.recording.exports.to_csv import header
from studio.recording.reading import Session

TIMELINE = "session_time"


def entity(name: str) -> str:
    return "/".join(name.split("."))


def write(session: Session, path: Path) -> list[str]:
    import rerun as rr

    rec = rr.RecordingStream("rehab-studio", recording_id=session.metadata.get("started_at") or session.folder.name)
    rec.save(str(path))
    rec.log("session", rr.TextDocument(json.dumps(_about(session), indent=2), media_type="text/markdown"), static=True)
    for spec in session.specs:
        t, values = session.signal(spec.name)
        if not len(t):
            continue
        path_ = f"signals/{entity(spec.name)}"
        rec.log(path_, rr.SeriesLines(names=header(spec)), static=True)
        rec.send_columns(path_, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                         columns=rr.Scalars.columns(scalars=values))
        if spec.size == 3 and spec.name.endswith(".position"):
            rec.send_columns(f"world/{entity(spec.name)}", indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                             columns=rr.Points3D.columns(positions=values).partition([1] * len(t)))
    for event in session.events():
        rec.set_time(TIMELINE, duration=event.t)
        rec.log(f"events/{entity(event.kind)}", rr.TextLog(json.dumps(event.payload), level=_level(event.kind)))
    notes = _scene(rec, session)
    rec.flush()
    rec.disconnect()
    return notes


def _about(session: Session) -> dict:
    meta = session.metadata
    return {"task_hash": meta.get("task_hash"), "started_at": meta.get("started_at"), "status": session.status,
            "software": meta.get("software"), "units": meta.get("units")}


def _level(kind: str) -> str:
    return "ERROR" if kind == "fault" else "WARN" if kind.startswith("recording.") else "INFO"


def _scene(rec, session: Session) -> list[str]:
    """Log the task's scene as static meshes; a note instead when there is none or it fails to build."""
    import rerun as rr

    if not session.task:
        return ["scene: skipped (the session's metadata names no task)"]
    try:
        import tasks
        from tasks.scene_meshes import geom_meshes

        scene = tasks.compile_task(tasks.Task.from_json(session.task))
        data = scene.make_data()
        meshes = geom_meshes(scene.model)
    except Exception as exc:  # noqa: BLE001 - a scene that does not build must not cost the export
        return [f"scene: skipped (the task did not compile: {type(exc).__name__}: {exc})"]
    for m in meshes:
        rotation, origin = data.xmat[m.body_id].reshape(3, 3), data.xpos[m.body_id]
        vertices = np.asarray(m.mesh.vertices) @ rotation.T + origin
        rec.log(f"world/scene/{m.name}", rr.Mesh3D(vertex_positions=vertices, triangle_indices=np.asarray(m.mesh.faces),
                                                   albedo_factor=[float(c) for c in m.rgba]), static=True)
    return []
