"""Preview run (filled in when tasks.simulate lands)."""


class PreviewPanel:
    def __init__(self, server, session, show_edit_scene):
        self.server = server
        server.gui.add_markdown("Preview: coming")

    def stop(self):
        pass
