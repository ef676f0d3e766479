"""The clinic database schema (SQLAlchemy 2 declarative models).

Identifiable data lives in `patient_identities` only; everything a search, a library or a
de-identified export needs about a patient is in `patient_descriptors` (age band, affected side,
diagnosis code, impairment scores). Tasks are versioned by the SHA-256 of their canonical JSON.
The schema is created and changed by the Alembic migrations in `studio/clinic/migrations`, never
by `create_all`, so a clinic database can always be upgraded in place.
"""

from __future__ import annotations

from datetime import date, datetime

from sqlalchemy import (JSON, Boolean, CheckConstraint, Column, Date, DateTime, Float, ForeignKey, Integer,
                        LargeBinary, String, Table, Text, UniqueConstraint)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

ROLES = ("admin", "therapist", "patient", "researcher")
AFFECTED_SIDES = ("left", "right", "bilateral", "none")
CONSENT_SCOPES = ("treatment", "research", "library")


class Base(DeclarativeBase):
    pass


class Clinic(Base):
    __tablename__ = "clinics"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class User(Base):
    __tablename__ = "users"
    __table_args__ = (CheckConstraint(f"role IN {ROLES}", name="ck_users_role"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int] = mapped_column(ForeignKey("clinics.id"))
    username: Mapped[str] = mapped_column(String(100), unique=True)
    role: Mapped[str] = mapped_column(String(20))
    password_hash: Mapped[str] = mapped_column(String(200))
    patient_id: Mapped[int | None] = mapped_column(ForeignKey("patients.id"))  # a patient's own record
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class AuthToken(Base):
    """A login session. Only the token's SHA-256 is stored, so a copied database grants nothing."""

    __tablename__ = "auth_tokens"
    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"))
    token_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    expires_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class Patient(Base):
    __tablename__ = "patients"
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int] = mapped_column(ForeignKey("clinics.id"))
    code: Mapped[str] = mapped_column(String(40), unique=True)  # random, not derived from any identifier
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    identity: Mapped[PatientIdentity] = relationship(back_populates="patient", uselist=False)
    descriptor: Mapped[PatientDescriptor] = relationship(back_populates="patient", uselist=False)


class PatientIdentity(Base):
    """Everything that identifies a patient (HIPAA Safe Harbor classes); read only through audit."""

    __tablename__ = "patient_identities"
    __table_args__ = (UniqueConstraint("clinic_id", "mrn", name="uq_patient_identities_clinic_mrn"),)
    patient_id: Mapped[int] = mapped_column(ForeignKey("patients.id", ondelete="CASCADE"), primary_key=True)
    clinic_id: Mapped[int] = mapped_column(ForeignKey("clinics.id"))
    name: Mapped[str] = mapped_column(String(200))
    birth_date: Mapped[date] = mapped_column(Date)
    mrn: Mapped[str] = mapped_column(String(64))
    phone: Mapped[str | None] = mapped_column(String(64))
    email: Mapped[str | None] = mapped_column(String(200))
    address: Mapped[str | None] = mapped_column(String(400))
    city: Mapped[str | None] = mapped_column(String(100))
    state: Mapped[str | None] = mapped_column(String(100))
    zip: Mapped[str | None] = mapped_column(String(16))
    extra: Mapped[dict] = mapped_column(JSON, default=dict)  # other identifiers: SSN, health plan, licence ...
    notes: Mapped[str | None] = mapped_column(Text)
    patient: Mapped[Patient] = relationship(back_populates="identity")


class PatientDescriptor(Base):
    """What describes a patient without identifying them: used by search, library and exports."""

    __tablename__ = "patient_descriptors"
    patient_id: Mapped[int] = mapped_column(ForeignKey("patients.id", ondelete="CASCADE"), primary_key=True)
    age_band: Mapped[str] = mapped_column(String(10))  # "60-69", or "90+" (Safe Harbor)
    affected_side: Mapped[str] = mapped_column(String(10))
    diagnosis_code: Mapped[str] = mapped_column(String(16))  # ICD-10, e.g. I63.9
    impairment: Mapped[dict] = mapped_column(JSON, default=dict)  # score name -> value, e.g. fugl_meyer_ue
    patient: Mapped[Patient] = relationship(back_populates="descriptor")


class Task(Base):
    __tablename__ = "tasks"
    __table_args__ = (UniqueConstraint("name", "version", name="uq_tasks_name_version"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    content_hash: Mapped[str] = mapped_column(String(64), unique=True)
    name: Mapped[str] = mapped_column(String(200))
    version: Mapped[int] = mapped_column(Integer)  # 1, 2, ... per name, one per distinct content
    document: Mapped[dict] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class Session(Base):
    __tablename__ = "sessions"
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int] = mapped_column(ForeignKey("clinics.id"))
    patient_id: Mapped[int] = mapped_column(ForeignKey("patients.id"))
    task_id: Mapped[int] = mapped_column(ForeignKey("tasks.id"))
    therapist_id: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
    folder: Mapped[str] = mapped_column(String(1000), unique=True)
    mode: Mapped[str] = mapped_column(String(40))
    started_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    duration_s: Mapped[float] = mapped_column(Float)
    metrics: Mapped[dict] = mapped_column(JSON, default=dict)  # outcome metrics, SI units
    metadata_doc: Mapped[dict] = mapped_column(JSON, default=dict)  # the folder's metadata JSON
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


model_demonstrations = Table(
    "model_demonstrations", Base.metadata,
    Column("model_id", ForeignKey("learnt_models.id", ondelete="CASCADE"), primary_key=True),
    Column("demonstration_id", ForeignKey("demonstrations.id"), primary_key=True),
)


class Demonstration(Base):
    __tablename__ = "demonstrations"
    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    signals: Mapped[list] = mapped_column(JSON)  # signal names recorded
    position_signal: Mapped[str | None] = mapped_column(String(200))  # the one the trajectory features come from
    n_samples: Mapped[int] = mapped_column(Integer)
    duration_s: Mapped[float] = mapped_column(Float)
    features: Mapped[bytes] = mapped_column(LargeBinary)  # float32 trajectory embedding (features.trajectory_features)
    # the signals (npz, session_folder.signals_npz; no image/biometric channels), read once at ingestion so
    # that exports and publishing need not decode the MCAP again
    data: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)  # loaded only when asked for
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class LearntModel(Base):
    """A learnt behaviour (an lfd model file document) with its provenance."""

    __tablename__ = "learnt_models"
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int] = mapped_column(ForeignKey("clinics.id"))
    task_id: Mapped[int | None] = mapped_column(ForeignKey("tasks.id"))
    kind: Mapped[str] = mapped_column(String(20))
    document: Mapped[dict] = mapped_column(JSON)
    parameters: Mapped[dict] = mapped_column(JSON, default=dict)  # training parameters (K, reg, seed, ...)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
    origin: Mapped[str | None] = mapped_column(String(200))  # library entry id when imported
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    demonstrations: Mapped[list[Demonstration]] = relationship(secondary=model_demonstrations)


class Consent(Base):
    __tablename__ = "consents"
    __table_args__ = (CheckConstraint(f"scope IN {CONSENT_SCOPES}", name="ck_consents_scope"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[int] = mapped_column(ForeignKey("patients.id", ondelete="CASCADE"))
    scope: Mapped[str] = mapped_column(String(20))
    granted: Mapped[bool] = mapped_column(Boolean)
    recorded_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
    recorded_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class AuditEvent(Base):
    """One link of the audit hash chain: hash = SHA-256(prev_hash + canonical JSON of the event)."""

    __tablename__ = "audit_events"
    seq: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    at: Mapped[str] = mapped_column(String(40))  # ISO 8601 UTC, kept as text so the hash input is exact
    actor: Mapped[str] = mapped_column(String(100))
    action: Mapped[str] = mapped_column(String(60))
    target: Mapped[str] = mapped_column(String(200))
    detail: Mapped[dict] = mapped_column(JSON, default=dict)
    prev_hash: Mapped[str] = mapped_column(String(64))
    hash: Mapped[str] = mapped_column(String(64))


class AuditHead(Base):
    """The chain's last link, updated in the same transaction: a cut-off tail shows as a mismatch."""

    __tablename__ = "audit_head"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    seq: Mapped[int] = mapped_column(Integer)
    hash: Mapped[str] = mapped_column(String(64))


class LibraryEntry(Base):
    """A published interaction: the signed bundle itself plus the columns search needs."""

    __tablename__ = "library_entries"
    id: Mapped[str] = mapped_column(String(64), primary_key=True)  # SHA-256 of the bundle's manifest
    origin: Mapped[str] = mapped_column(String(200))  # the signing clinic's key fingerprint
    task_hash: Mapped[str] = mapped_column(String(64), index=True)
    task_name: Mapped[str] = mapped_column(String(200), index=True)
    kind: Mapped[str] = mapped_column(String(20))
    descriptors: Mapped[dict] = mapped_column(JSON)
    head: Mapped[bytes] = mapped_column(LargeBinary)  # the bundle's signed part without demonstrations (bundles.head)
    bundle: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    published_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class LibraryDemonstration(Base):
    __tablename__ = "library_demonstrations"
    id: Mapped[int] = mapped_column(primary_key=True)
    entry_id: Mapped[str] = mapped_column(ForeignKey("library_entries.id", ondelete="CASCADE"), index=True)
    vector: Mapped[bytes] = mapped_column(LargeBinary)  # float32 [descriptor features, trajectory features]
