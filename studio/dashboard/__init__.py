"""The therapist's dashboard: live sessions, progress across sessions, session and FCE reports.

`studio.dashboard.fce` holds the Functional Capacity Evaluation scoring (PILE lift progression, effort
consistency, DOT physical demand level); movement metrics live in `studio.biomech.movement`.
"""
