"""The assistance level scales what the learnt model does, between none (0) and as learnt (1)."""
from types import SimpleNamespace

import numpy as np
import pytest

from studio.session.assist import ScaledAssist, ScaledPivot


class _Spring:
    name, stiffness, damping = "learnt impedance", 100.0, 0.0

    def render(self, tool):
        return np.array([100.0 * (0.3 - tool.position[0]), 0.0, 0.0])

    def reset(self):
        pass


@pytest.mark.parametrize("level", [0.0, 0.25, 1.0])
def test_a_scaled_element_gives_the_level_times_the_learnt_force(level):
    element = ScaledAssist(_Spring(), level)
    tool = SimpleNamespace(position=np.array([0.1, 0.0, 0.0]))
    assert element.render(tool) == pytest.approx([level * 20.0, 0.0, 0.0])
    assert element.stiffness == 100.0 and element.name == "learnt impedance"  # the rest is the element's


@pytest.mark.parametrize("level", [0.0, 0.5, 1.0])
def test_a_scaled_pivot_blends_the_start_height_and_the_learnt_one(level):
    scenario = SimpleNamespace(pivot_z0=0.9, pivot_target=None)

    def learnt(x, v):
        scenario.pivot_target = 0.7
    ScaledPivot(learnt, scenario, level)(np.zeros(3), np.zeros(3))
    assert scenario.pivot_target == pytest.approx(0.9 - 0.2 * level)


def test_real_time_priority_is_admitted_while_the_sessions_fit_the_cores_but_the_spare(tmp_path, monkeypatch):
    from pathlib import Path

    from studio.dashboard import live as live_module
    from studio.dashboard.live import RT_CORE_SHARE, RT_SPARE_CORES, LiveManager, LiveSession, SessionSpec

    monkeypatch.setattr(live_module.os, "cpu_count", lambda: 4)
    manager = LiveManager(tmp_path)
    try:
        measured = LiveSession("done", SessionSpec({}, "drawer", 1, realtime=True), Path(tmp_path), "ann", ended=True,
                               outcome={"cpu_per_tick_s": 400e-6})  # a finished session measured 0.4 ms a tick
        manager.sessions["done"] = measured
        admitted = 0
        while manager._admit_realtime():
            admitted += 1
            spec = SessionSpec({}, "drawer", 1, realtime=True, realtime_priority=True)
            manager.sessions[f"s{admitted}"] = LiveSession(f"s{admitted}", spec, Path(tmp_path), "ann")
        assert admitted == int(RT_CORE_SHARE * (4 - RT_SPARE_CORES) / 0.4e-3 / 1000.0)  # 2.1 cores / 0.4 core each
        manager.sessions["s1"].ended = True  # one ends: room for one more
        assert manager._admit_realtime()
    finally:
        manager._closing = True


def test_the_assistance_level_is_public_range_checked_and_scales_force_and_pivot():
    from studio.session.assist import Assist

    assist = Assist(_Spring())
    tool = SimpleNamespace(position=np.array([0.1, 0.0, 0.0]))
    assert assist.level == 1.0 and assist.element.render(tool) == pytest.approx([20.0, 0.0, 0.0])
    assist.level = 0.25
    assert assist.element.render(tool) == pytest.approx([5.0, 0.0, 0.0])
    for bad in (1.5, -0.1, float("nan"), True, "1"):
        with pytest.raises(ValueError, match=r"assistance: must be a number between 0 and 1"):
            assist.level = bad
    assert assist.level == 0.25  # a refused level changes nothing
    scenario = SimpleNamespace(pivot_z0=0.9, pivot_target=None)

    def learnt(x, v):
        scenario.pivot_target = 0.7
    pivot = Assist(None, learnt, scenario, level=0.5)
    pivot.before_tick(0.0, np.zeros(3), np.zeros(3))
    assert scenario.pivot_target == pytest.approx(0.8)
