"""The Library tab: start from a template, and the palette of library items by category (each with
its thumbnail and an Add button that places the item at a free, reachable spot near the middle of
the view of the tab that asked)."""

from __future__ import annotations

import base64

import assets
import tasks

from studio.editor.fields import plain_words

CATEGORY_TITLES = {"FCE": "FCE items", "ADL": "Daily-living items", "tool": "Tools (robot flange)",
                   "furniture": "Furniture"}
THUMBNAIL_PX = 96


def thumbnail_html(item: assets.Asset) -> str:
    """An <img> of the item's thumbnail (the asset library renders it), or '' if it has none."""
    render = getattr(assets, "thumbnail", None)
    render = getattr(render, "thumbnail", render)  # the function, also when the submodule shadows it
    if not callable(render):
        return ""
    try:
        png = render(item, THUMBNAIL_PX)
    except (ValueError, RuntimeError, OSError):
        return ""
    data = base64.b64encode(png).decode("ascii")
    return (f'<img alt="{item.display_name}" src="data:image/png;base64,{data}" '
            f'width="{THUMBNAIL_PX}" height="{THUMBNAIL_PX}" style="display:block;margin:0 auto"/>')


def view_centre(client) -> tuple[float, float] | None:
    """Where the tab's camera looks, on the floor (x, y in m), or None without a camera yet."""
    camera = getattr(client, "camera", None)
    look_at = getattr(camera, "look_at", None) if camera is not None else None
    return None if look_at is None else (float(look_at[0]), float(look_at[1]))


class LibraryPanel:
    def __init__(self, gui, session, guarded):
        self.gui, self.session, self._guarded = gui, session, guarded
        self._build_templates()
        self._build_palette()

    def _build_templates(self) -> None:
        with self.gui.add_folder("Start from a template"):
            names = list(tasks.templates.names())
            current = self.session.template_of_task()
            first = current or ("painting_wall" if "painting_wall" in names else names[0])
            self.template_choice = self.gui.add_dropdown("Template", names, initial_value=first)
            button = self.gui.add_button("Use template", hint="Opens the template as a new, unsaved task "
                                                              "(undo brings the previous one back)")
        button.on_click(lambda e: self._guarded(
            e.client, lambda: self.session.apply_template(self.template_choice.value)))

    def _build_palette(self) -> None:
        by_category: dict[str, list[assets.Asset]] = {}
        for item in assets.all_assets():
            by_category.setdefault(item.category, []).append(item)
        for category in assets.CATEGORIES:
            items = by_category.get(category, [])
            if not items:
                continue
            with self.gui.add_folder(CATEGORY_TITLES.get(category, category)):
                for item in items:
                    html = thumbnail_html(item)
                    if html:
                        self.gui.add_html(html)
                    hint = plain_words(item.description) if item.description else None
                    button = self.gui.add_button(f"Add {item.display_name}", hint=hint)
                    button.on_click(lambda e, asset_id=item.id: self._guarded(
                        e.client, lambda: self.session.add_from_palette(asset_id, near=view_centre(e.client))))

    def refresh(self, change=None) -> None:
        """Show the template the task came from (if it came from one)."""
        current = self.session.template_of_task()
        if current is not None and self.template_choice.value != current:
            self.template_choice.value = current
