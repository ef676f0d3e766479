"""Rehab Studio: what people touch (CLI, editor, sessions, AR, biomechanics reports)."""
