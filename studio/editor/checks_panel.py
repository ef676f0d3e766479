"""The Checks tab and the summary line under the status: what the live checks found (validation,
collisions between objects, the patient and the arm, the arm's reach), from the check thread."""

from __future__ import annotations


class ChecksPanel:
    """`details` is built in the Checks tab, `summary` wherever the page wants its one line."""

    def __init__(self, gui, summary):
        self.summary = summary
        self.details = gui.add_markdown("Checking...")
        self.report = None

    def show(self, report, scene) -> None:
        self.report = report
        self.summary.content = report.summary_markdown()
        self.details.content = report.details_markdown()
        report.show_in_scene(scene)
