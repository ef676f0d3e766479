"""The audit log: an append-only hash chain of every read and write of identifiable data.

Each event's hash is SHA-256(previous hash + canonical JSON of the event's content). The sequence
number is storage order only, not hashed, so verification can tell the three kinds of tampering
apart: a changed row no longer matches its own hash; a deleted row leaves a gap in the sequence and
a successor whose predecessor hash matches nothing; a reordered row links to a predecessor stored
elsewhere. `audit_head` keeps the last link (written in the same transaction as every event), so a
cut-off tail is found too.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from datetime import datetime, timezone

from sqlalchemy import select
from sqlalchemy.orm import Session

from studio.clinic.models import AuditEvent, AuditHead

GENESIS = "0" * 64


def _event_hash(prev_hash: str, at: str, actor: str, action: str, target: str, detail: dict) -> str:
    content = json.dumps({"at": at, "actor": actor, "action": action, "target": target, "detail": detail},
                         sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256((prev_hash + content).encode("utf-8")).hexdigest()


def append(db: Session, actor: str, action: str, target: str, detail: dict | None = None) -> AuditEvent:
    """Append one event inside the caller's transaction (it commits or rolls back with the data)."""
    head = db.get(AuditHead, 1, with_for_update=True)  # PostgreSQL: row lock serialises appenders
    if head is None:
        raise RuntimeError("audit_head is missing: the database was not created by the clinic migrations")
    at = datetime.now(timezone.utc).isoformat(timespec="microseconds")
    detail = dict(detail or {})
    digest = _event_hash(head.hash, at, actor, action, target, detail)
    event = AuditEvent(seq=head.seq + 1, at=at, actor=actor, action=action, target=target, detail=detail,
                       prev_hash=head.hash, hash=digest)
    db.add(event)
    head.seq, head.hash = event.seq, digest
    db.flush()
    return event


@dataclass(frozen=True)
class AuditProblem:
    seq: int
    kind: str  # "changed", "deleted", "reordered", "truncated"
    message: str


def verify(db: Session) -> tuple[int, list[AuditProblem]]:
    """(number of events, problems found); an intact chain gives no problems."""
    rows = db.scalars(select(AuditEvent).order_by(AuditEvent.seq)).all()
    stored_at = {row.hash: row.seq for row in rows}
    problems: list[AuditProblem] = []
    moved: set[int] = set()
    expected_seq, expected_prev = 1, GENESIS
    for row in rows:
        if row.seq != expected_seq:
            missing = f"{expected_seq}" if row.seq == expected_seq + 1 else f"{expected_seq}..{row.seq - 1}"
            problems.append(AuditProblem(expected_seq, "deleted", f"event {missing} deleted (sequence jumps to {row.seq})"))
        if _event_hash(row.prev_hash, row.at, row.actor, row.action, row.target, row.detail) != row.hash:
            problems.append(AuditProblem(row.seq, "changed",
                                         f"event {row.seq} changed ({row.action} {row.target} by {row.actor}: "
                                         f"its content no longer matches its hash)"))
        elif row.prev_hash != expected_prev and row.seq == expected_seq:
            if row.prev_hash in stored_at:
                if stored_at[row.prev_hash] in moved:  # follows a moved event: a consequence, not a move
                    expected_seq, expected_prev = row.seq + 1, row.hash
                    continue
                moved.add(row.seq)
                problems.append(AuditProblem(row.seq, "reordered",
                                             f"event {row.seq} reordered (in the chain it follows event "
                                             f"{stored_at[row.prev_hash]}, but is stored after event {row.seq - 1})"))
            else:
                problems.append(AuditProblem(row.seq, "deleted",
                                             f"the event before event {row.seq} was deleted or replaced "
                                             f"(its predecessor hash matches no stored event)"))
        expected_seq, expected_prev = row.seq + 1, row.hash
    head = db.get(AuditHead, 1)
    last_seq = rows[-1].seq if rows else 0
    if head is not None and (head.seq, head.hash) != (last_seq, expected_prev):
        problems.append(AuditProblem(last_seq + 1, "truncated",
                                     f"events after {last_seq} deleted (the chain head records event {head.seq})"))
    return len(rows), problems
