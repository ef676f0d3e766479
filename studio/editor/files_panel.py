"""The Files tab (save, download, open, upload, new), and the prompt at the top of the page when an
autosave is newer than the saved file. Saving over a file that holds another task asks first."""

from __future__ import annotations

import time

from studio.editor.session import OverwriteRefused


def _stem(name: str | None) -> str:
    return name[:-5] if name else ""


class FilesPanel:
    def __init__(self, gui, session, guarded):
        self.gui, self.session, self._guarded = gui, session, guarded
        with gui.add_folder("Save"):
            self.file_name = gui.add_text("File name", _stem(session.file_name),
                                          hint="saved as NAME.json in the task folder")
            save = gui.add_button("Save", icon="device-floppy", hint="Ctrl+S")
            download = gui.add_button("Download", icon="download")
        save.on_click(lambda e: self.save(e.client))
        download.on_click(lambda e: self.download(e.client))
        with gui.add_folder("Open"):
            self.open_choice = gui.add_dropdown("Task file", ("",))
            open_button = gui.add_button("Open")
            upload = gui.add_upload_button("Upload a task file", mime_type="application/json")
            new = gui.add_button("New empty task", color="gray")
        open_button.on_click(lambda e: self._guarded(e.client, lambda: session.load(self.open_choice.value)))
        upload.on_upload(lambda e: self._guarded(e.client, lambda: session.upload(upload.value.name, upload.value.content)))
        new.on_click(lambda e: self._guarded(e.client, session.new_empty))
        self.folder_info = gui.add_markdown(f"Task folder: `{session.folder.root}`")
        self.autosave_info = gui.add_markdown("")
        self.refresh()

    def refresh(self, change=None) -> None:
        names = tuple(n[:-5] for n in self.session.folder.names()) or ("",)
        if tuple(self.open_choice.options) != names:
            self.open_choice.options = names

    def on_file(self) -> None:
        self.file_name.value = _stem(self.session.file_name)
        self.refresh()

    def on_autosave(self, path) -> None:
        self.autosave_info.content = (f"Autosaved {time.strftime('%H:%M:%S')} to "
                                      f"`{path.relative_to(self.session.folder.root)}`")

    def save(self, client, overwrite: bool = False) -> None:
        name = self.file_name.value.strip()

        def save():
            try:
                return self.session.save(name, overwrite=overwrite)
            except OverwriteRefused as refused:
                return refused  # a question, not a refusal: asked below

        result = self._guarded(client, save)
        if isinstance(result, OverwriteRefused) and client is not None:
            self._ask_overwrite(client, result)
        elif not isinstance(result, Exception) and client is not None:
            client.add_notification("Saved", str(result), color="green", auto_close_seconds=3.0)

    def _ask_overwrite(self, client, refused: OverwriteRefused) -> None:
        with client.gui.add_modal("Replace the file?") as modal:
            client.gui.add_markdown(f"`{refused.file_name}` holds another task (**{refused.other_name}**). "
                                    "Replace it with this one?")
            replace = client.gui.add_button("Replace the file", color="red")
            cancel = client.gui.add_button("Cancel", color="gray")

        def answer(overwrite: bool) -> None:
            modal.close()
            if overwrite:
                self.save(client, overwrite=True)

        replace.on_click(lambda e: answer(True))
        cancel.on_click(lambda e: answer(False))

    def download(self, client) -> None:
        name, content = self.session.download()
        if client is not None:
            client.send_file_download(name, content)


def restore_prompt(gui, session, guarded):
    """The folder shown at the top when the editor starts and an autosave is newer than the saved
    file: restore it, or keep the file."""
    pending = session.pending_autosave
    with gui.add_folder("Unsaved work found", visible=pending is not None) as prompt:
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(pending.stat().st_mtime)) if pending else ""
        gui.add_markdown(f"An autosave from **{when}** is newer than the saved file "
                         f"(`{session.file_name or 'untitled'}`). Restore it, or keep the saved file?")
        restore = gui.add_button("Restore autosave", icon="history", color="orange")
        discard = gui.add_button("Keep saved file", color="gray", hint="the autosave is deleted")
    restore.on_click(lambda e: guarded(e.client, session.restore_autosave))
    discard.on_click(lambda e: guarded(e.client, session.discard_autosave))
    return prompt
