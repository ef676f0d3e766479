"""What a therapist sees in the page (issue 15, item 17), in headless Chromium: the tab's title, a
number field that refuses letters, labels that are not cut off."""

import pytest

import tasks

pytestmark = [pytest.mark.browser, pytest.mark.xdist_group("browser")]

# Text the page cuts: an element that hides its overflow (a button's caption does) or ends it with an
# ellipsis, and whose text is wider than its box.
CUT_OFF_JS = """() => Array.from(document.querySelectorAll('*')).filter(e => {
    if (!e.offsetParent || e.children.length || !e.textContent.trim()) return false;
    const style = getComputedStyle(e);
    const hides = ['hidden', 'clip'].includes(style.overflowX) || style.textOverflow === 'ellipsis';
    return hides && e.scrollWidth > e.clientWidth + 1;
}).map(e => e.textContent)"""


def test_tab_title_names_the_task_and_letters_in_a_number_are_refused(editor_server, open_page, until):
    server = editor_server(task=tasks.templates.make("drawer"))
    page = open_page(server)
    name = server.session.task.name
    until(lambda: name in page.page.title(), message="the task's name in the tab title")
    page.tab("Scene")
    page.click("drawer")
    until(lambda: server.session.selection == "drawer", message="drawer selected")
    page.tab("Object")
    before = server.session.task.to_json()
    page.fill("x [m]", "abc")
    page.click("Apply position")
    page.expect_text("x [m]: must be a number")
    assert page.field("x [m]").input_value() == "abc"  # kept, to be corrected; not blanked
    assert server.session.task.to_json() == before
    page.fill("travel [m]", "5")
    page.click("Apply parameters")
    page.expect_text("travel [m]: must be")  # the field's label, not objects[0].params.travel_m
    assert page.page.get_by_text("objects[0].params").count() == 0
    # Renaming the task renames the tab.
    page.tab("Task")
    page.fill("Name", "Open the kitchen drawer")
    page.click("Apply")
    until(lambda: "Open the kitchen drawer" in page.page.title(), message="renamed tab title")


def test_no_label_is_cut_off(editor_server, open_page, until):
    server = editor_server(task=tasks.templates.make("bar_lift"))
    page = open_page(server)
    door = server.session.add_from_palette("self_closing_door")
    cut = {}
    for tab in ("Library", "Scene", "Object", "Task", "Checks", "Preview", "Files"):
        page.tab(tab)
        for folder in ("Patient and robot",):
            if tab == "Task":
                page.page.get_by_text(folder, exact=True).first.click()  # opened: its labels count too
        page.synced()
        found = page.page.evaluate(CUT_OFF_JS)
        if found:
            cut[tab] = found
    assert server.session.selection == door
    assert not cut, cut
