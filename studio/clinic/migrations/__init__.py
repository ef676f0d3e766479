"""Alembic migrations of the clinic database (run by studio.clinic.db.upgrade)."""
