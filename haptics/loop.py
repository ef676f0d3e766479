"""One clock for the haptic session: a multi-rate scheduler and the 1 kHz haptic chain.

`Scheduler` runs tasks on a base tick (1 kHz by default). Time is explicit and exact: tick n is
t = n / base_rate, computed from the integer tick count (no accumulated floating-point drift), so a
run on simulated time is deterministic. A task at rate r runs on the first base tick at or after
each k / r; tasks due on the same tick run in the order they were added. `run(..., realtime=True)`
paces the same ticks against the wall clock and reports how late each tick started; `on_lateness(t,
lateness_s)`, if set, hears of every tick's lateness (the haptic loop feeds it to the safety
monitor). `stop()` ends a run at the next tick boundary.

`HapticLoop` is the chain of DESIGN.md on that clock:
sensor read -> wrench processing -> + contact wrench -> admittance -> safety -> robot command,
the haptic part at 1 kHz and the command stream at the controller's rate (125 Hz - 1 kHz).
"""
from __future__ import annotations

import math
import os
import struct
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .drivers.base import Command, Driver, DriverLost, RobotState
from .passivity import PassivityObserver
from .robot.rotations import rotation_rows
from .safety import SafetyMonitor


_FLOAT64 = np.dtype(np.float64)
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


@dataclass(frozen=True)
class LatenessReport:
    """How late the real-time ticks started (s): median, 99th percentile, worst; and how many
    started more than one base period late."""

    ticks: int
    p50_s: float
    p99_s: float
    max_s: float
    overruns: int

    def __str__(self) -> str:
        return (f"{self.ticks} ticks, lateness p50 {self.p50_s * 1e6:.0f} us, p99 {self.p99_s * 1e6:.0f} us, "
                f"max {self.max_s * 1e6:.0f} us, {self.overruns} overruns")


@dataclass
class _Task:
    name: str
    rate_hz: float
    fn: Callable[[float], None]
    start_tick: int
    runs: int = 0
    next_tick: int = 0
    period_ticks: int = 0  # base ticks between runs where the rate divides the base rate (0: it does not)


class Scheduler:
    def __init__(self, base_rate_hz: float = 1000.0):
        if not (math.isfinite(base_rate_hz) and base_rate_hz > 0):
            raise ValueError("base_rate_hz: must be a finite number > 0")
        self.base_rate_hz = float(base_rate_hz)
        self.tick = 0
        self._tasks: list[_Task] = []
        self.on_lateness: Callable[[float, float], None] | None = None
        self.stopped = False

    @property
    def time(self) -> float:
        return self.tick / self.base_rate_hz

    @property
    def dt(self) -> float:
        return 1.0 / self.base_rate_hz

    def add(self, name: str, rate_hz: float, fn: Callable[[float], None], offset_ticks: int = 0) -> None:
        """Run `fn(t)` at `rate_hz` (<= the base rate), starting `offset_ticks` base ticks from the
        current one: slower tasks given different offsets never fall on the same tick, so their
        costs do not add up in one tick's deadline."""
        if not (math.isfinite(rate_hz) and 0 < rate_hz <= self.base_rate_hz):
            raise ValueError(f"tasks[{name}].rate_hz: must be > 0 and <= the base rate {self.base_rate_hz:g} Hz")
        if isinstance(offset_ticks, bool) or not isinstance(offset_ticks, int) or offset_ticks < 0:
            raise ValueError(f"tasks[{name}].offset_ticks: must be an integer >= 0, got {offset_ticks!r}")
        if any(t.name == name for t in self._tasks):
            raise ValueError(f"tasks[{name}]: a task of that name is already scheduled")
        start = self.tick + offset_ticks
        ratio = self.base_rate_hz / float(rate_hz)
        # base = a whole number of periods exactly: runs * period is then the due tick exactly, as the
        # ceil in `step` gives it (runs * base / rate is a whole number, computed without rounding)
        period = int(ratio) if ratio == int(ratio) and int(ratio) * float(rate_hz) == self.base_rate_hz else 0
        self._tasks.append(_Task(name, float(rate_hz), fn, start_tick=start, next_tick=start, period_ticks=period))

    def stop(self) -> None:
        """End `run` at the next tick boundary (a driver lost, a stop command)."""
        self.stopped = True

    def runs(self, name: str) -> int:
        return next(t.runs for t in self._tasks if t.name == name)

    def rate(self, name: str) -> float:
        """The rate (Hz) of the task `name`."""
        return next(t.rate_hz for t in self._tasks if t.name == name)

    def step(self) -> float:
        """Run the tasks due on the current tick, then advance one tick. Returns the tick's time."""
        tick = self.tick
        t = tick / self.base_rate_hz
        for task in self._tasks:
            if task.next_tick <= tick:
                task.fn(t)
                runs = task.runs = task.runs + 1
                # the k-th run is due at k / rate: the first base tick at or after it
                task.next_tick = task.start_tick + (runs * task.period_ticks if task.period_ticks else
                                                    math.ceil(runs * self.base_rate_hz / task.rate_hz - 1e-9))
        self.tick = tick + 1
        return t

    def run(self, duration_s: float, realtime: bool = False) -> LatenessReport | None:
        """Run for `duration_s` of (simulated or real) time; in real time return the lateness."""
        n = int(round(duration_s * self.base_rate_hz))
        if not realtime:
            for _ in range(n):
                if self.stopped:
                    break
                self.step()
            return None
        lateness = np.zeros(n)
        start, dt = time.perf_counter(), self.dt
        done = 0
        while done < n and not self.stopped:
            target = start + done * dt
            wait_until(target)
            late = lateness[done] = time.perf_counter() - target
            if self.on_lateness is not None:
                self.on_lateness(self.time, late)
            self.step()
            done += 1
        lateness = lateness[:max(done, 1)]
        return LatenessReport(done, float(np.percentile(lateness, 50)), float(np.percentile(lateness, 99)),
                              float(lateness.max()), int(np.sum(lateness > dt)))


FIFO_PRIORITY = 50
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
_cpu_latency_request: int | None = None  # the open device: the kernel keeps the request while it is


def hold_cpus_awake() -> str | None:
    """Ask the kernel to keep idle CPUs out of the sleep states they wake from slowly (a PM QoS
    request of 0 us, held while this process keeps the device open: until `let_cpus_sleep` or its
    exit, kill -9 too). An idle CPU then polls and gives way to any work at once. On a VM whose
    idle vCPU halts, the loop's sleep otherwise ends up to milliseconds late (measured on 2 vCPUs at
    rest: lateness p99 2 ms, 4 % of ticks over 1 ms; held, p99 4-13 us). Returns a note if not allowed."""
    global _cpu_latency_request
    if _cpu_latency_request is not None:
        return None
    fd = None
    try:
        fd = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY)
        os.write(fd, struct.pack("=i", 0))
    except OSError as exc:
        if fd is not None:
            os.close(fd)
        return (f"idle CPUs may sleep deeply ({CPU_LATENCY_DEVICE}: {exc.strerror}); "
                "on a VM some ticks may start milliseconds late")
    _cpu_latency_request = fd
    return None


def let_cpus_sleep() -> None:
    """Withdraw `hold_cpus_awake`'s request."""
    global _cpu_latency_request
    if _cpu_latency_request is not None:
        os.close(_cpu_latency_request)
        _cpu_latency_request = None


def realtime_scheduling(cpu_index: int = -1) -> list[str]:
    """Pin this process to one CPU (`cpu_index` into the ones it may use: the session's loop takes
    the last, a stand-in controller the first), run it at SCHED_FIFO where the system allows it
    (root or CAP_SYS_NICE) and keep idle CPUs quick to wake (`hold_cpus_awake`). Returns notes on
    what could not be done."""
    awake_note = hold_cpus_awake()
    notes = [awake_note] if awake_note else []
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        try:
            os.sched_setaffinity(0, {cpus[cpu_index]})
        except OSError as exc:
            notes.append(f"cpu affinity not set ({exc.strerror})")
    if hasattr(os, "sched_setscheduler"):
        try:
            # children (the recorder, any tool it runs) start at normal priority, not at the loop's
            os.sched_setscheduler(0, os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0), os.sched_param(FIFO_PRIORITY))
        except (PermissionError, OSError) as exc:
            notes.append(f"SCHED_FIFO not allowed here ({getattr(exc, 'strerror', exc)}); running at normal priority")
    else:
        notes.append("SCHED_FIFO not available on this system; running at normal priority")
    return notes


def wait_until(target: float, clock=time.perf_counter) -> None:
    """Sleep most of the way to `clock() == target` (the OS wakes us late by tens of
    microseconds), then spin."""
    remaining = target - clock()
    if remaining > 3e-4:
        time.sleep(remaining - 2e-4)
    while clock() < target:
        pass


class HapticLoop:
    """The haptic chain on a `Scheduler`.

    driver: any `haptics.drivers` driver. admittance: an object with `.step(wrench (6,)) -> (6,)`
    (`haptics.Admittance`; with `output="position"` the displacement is differenced into a velocity).
    wrench_processor: turns the raw sensor load into the hand wrench in base axes
    (`haptics.WrenchProcessor`, `.step(raw_load, rotation_base_sensor)`); its default is a
    `WrenchProcessor()`, tared on the first sample. renderer: a `haptics.contact.ContactRenderer`
    or None. The safety monitor is applied on every command tick, last before `driver.send`.
    Passivity observers: `contact_observer` at the virtual environment's port (force the tool
    exerts on it, the reaction of the rendered one; tool velocity), `hand_observer` at the person's
    port (hand wrench force, velocity).

    A faulty sensor sample (the processor raises a ValueError, or sets `faulted`, as
    `WrenchProcessor(on_nan="flag")` does) is never integrated: `hand_wrench` reads NaN, the
    admittance rests, and the fault is kept until the next command tick, where it reaches the safety
    monitor as `SafetyInput.sensor_fault` even if good samples came in between (command rate below
    the haptic rate). Safety trips ("nan") and holds until `safety.reset()` and `enable()`.

    In real time, every tick's lateness goes to `safety.note_lateness`: a run of late ticks holds
    the robot (`late_ticks`). A driver that raises `DriverLost` (or an OSError) is a safe stop:
    safety trips `driver_lost`, a last hold is sent if the link takes it, and the run ends;
    `stop_reason` then says why.
    """

    def __init__(self, driver: Driver, admittance, safety: SafetyMonitor, renderer=None, wrench_processor=None,
                 haptic_rate_hz: float = 1000.0, command_rate_hz: float = 1000.0):
        if not 125.0 <= command_rate_hz <= haptic_rate_hz:
            raise ValueError(f"command_rate_hz: must be between 125 Hz and the haptic rate {haptic_rate_hz:g} Hz")
        self.driver, self.admittance, self.safety, self.renderer = driver, admittance, safety, renderer
        if wrench_processor is None:
            from .forces import WrenchProcessor

            wrench_processor = WrenchProcessor()
        self.wrench_processor = wrench_processor
        self._tare_pending = hasattr(wrench_processor, "tare")
        # a processor that takes the sensor's quaternion (`WrenchProcessor.step_quat`) rotates in its own call
        self._step_quat = getattr(wrench_processor, "step_quat", None)
        self.scheduler = Scheduler(haptic_rate_hz)
        self.dt = self.scheduler.dt
        self._position_output = getattr(admittance, "output", "velocity") == "position"
        self._last_displacement = None
        from . import _loop_kernels  # the glue's small compiled calls (numba); loaded here, not on import

        self._rotation_into, self._all_finite = _loop_kernels.rotation_into, _loop_kernels.all_finite
        self._ports = _loop_kernels.ports
        _loop_kernels.warm()  # compile (or load numba's disk cache) here, not on the first tick
        self.contact_observer = PassivityObserver(self.dt, reaction=True)  # given the rendered force
        self.hand_observer = PassivityObserver(self.dt)
        self.state: RobotState | None = None
        self.hand_wrench = np.zeros(6)
        self.sensor_fault = False  # a faulty sample since the last command tick
        self.contact_wrench = np.zeros(6)
        self.velocity_command = np.zeros(6)
        self.sent: Command = Command.hold()
        self.stop_reason: str | None = None
        self.scheduler.add("haptic", haptic_rate_hz, self.haptic_tick)
        self.scheduler.add("command", command_rate_hz, self.command_tick)
        if hasattr(safety, "note_lateness"):
            self.scheduler.on_lateness = safety.note_lateness

    def haptic_tick(self, t: float) -> None:
        try:
            self.driver.advance_to(t)
            state = self.driver.read()
        except (DriverLost, OSError) as err:
            return self._safe_stop(t, err)
        self.state = state
        processor, step_quat = self.wrench_processor, self._step_quat
        if step_quat is None or self._tare_pending:
            rotation = self._rotation(state.flange_quat)  # unchecked: a NaN reaches safety, not a raise
            if self._tare_pending:
                processor.tare(state.wrench_sensor, rotation)
                self._tare_pending = False
        else:
            rotation = None  # made from the quaternion in the processor's own compiled call
        try:
            hand = self.hand_wrench = np.asarray(processor.step(state.wrench_sensor, rotation) if rotation is not None
                                                 else step_quat(state.wrench_sensor, state.flange_quat), dtype=float)
            faulted = getattr(self.wrench_processor, "faulted", False) or not (
                self._all_finite(hand) if hand.ndim == 1 else all(map(math.isfinite, hand.tolist())))
        except ValueError:
            faulted = True
        if faulted:  # whether it raised or was flagged: no hand wrench, and safety must hear of it
            hand = self.hand_wrench = np.full(6, np.nan)
            self.sensor_fault = True
        renderer = self.renderer
        if renderer is not None:
            contact = renderer.render(state.flange_pos, state.flange_quat, state.flange_twist)
            tool_velocity = renderer.tool_state.velocity
        else:
            contact, tool_velocity = np.zeros(6), _ZERO3
        self.contact_wrench = contact
        total = np.empty(6)
        try:  # total = hand + contact, and both ports' powers, in one compiled call
            contact_power, hand_power, finite = self._ports(hand, contact, tool_velocity, state.flange_twist, total)
        except TypeError:  # not float64 vectors: as such
            contact_power, hand_power, finite = self._ports(
                *(np.asarray(v, dtype=float).reshape(-1) for v in (hand, contact, tool_velocity, state.flange_twist)),
                total)
        if renderer is not None:
            self.contact_observer.add_power(contact_power)
        if not faulted:  # a NaN would make the observed energy NaN for good
            self.hand_observer.add_power(hand_power)
        if not finite:
            # Never integrate a bad sample: the admittance would carry NaN forever. Stop the virtual
            # motion instead; the NaN hand wrench reaches safety, which trips and holds.
            self._rest_admittance()
            return
        out = np.asarray(self.admittance.step(total), dtype=float)
        if self._position_output:
            last = out if self._last_displacement is None else self._last_displacement
            self._last_displacement, out = out, (out - last) / self.dt
        self.velocity_command = out

    def _rotation(self, quat) -> np.ndarray:
        """The sensor's rotation (3, 3) from the flange quaternion, as `rotation_rows` computes it
        (a new array; a wrong shape or a zero quaternion raises as `rotation_rows` does)."""
        q = np.asarray(quat, dtype=float)
        rotation = np.empty((3, 3))
        if q.shape != (4,) or not self._rotation_into(q, rotation):
            return np.array(rotation_rows(q))
        return rotation

    def command_tick(self, t: float) -> None:
        state = self.state
        if self.stop_reason is not None or state is None:
            return
        fault, self.sensor_fault = self.sensor_fault, False
        velocity = self.velocity_command
        if type(velocity) is not np.ndarray or velocity.dtype is not _FLOAT64 or velocity.shape != (6,):
            velocity = Command.cartesian_velocity(velocity).values  # checked as the command's constructor does
        # what `safety.check` of Command("cartesian_velocity", velocity) and the state's SafetyInput returns
        self.sent = self.safety.check_values(t, "cartesian_velocity", velocity, self.hand_wrench, state.flange_pos,
                                             state.flange_twist, state.q, state.dq, state.stamp, fault)
        if self.sent.mode == "hold":
            # The arm holds (tripped or not enabled): the admittance holds with it, so motion after
            # an enable starts from rest rather than from what it integrated meanwhile.
            self._rest_admittance()
        try:
            self.driver.send(self.sent)
        except (DriverLost, OSError) as err:
            self._safe_stop(t, err)

    def resume(self) -> None:
        """Before ticks are paced again (the start, after a pause): a driver that can (`UdpDriver`)
        asks for a fresh state, so that a silence of ours is not judged a lost link, nor the
        catch-up ticks after it a stale sensor. A link that does not answer is a safe stop."""
        resume = getattr(self.driver, "resume", None)
        if resume is not None and self.stop_reason is None:
            try:
                resume()
            except (DriverLost, OSError) as err:
                self._safe_stop(self.scheduler.time, err)

    def _safe_stop(self, t: float, err: Exception) -> None:
        """The driver is gone: trip safety, send a last hold if the link takes it, end the run."""
        detail = f"{type(err).__name__}: {err}"
        self.safety.driver_lost(t, detail)
        self.stop_reason = f"driver lost: {detail}"
        self.sent = Command.hold()
        self._rest_admittance()
        try:
            self.driver.send(self.sent)
        except (DriverLost, OSError):
            pass
        self.scheduler.stop()

    def _rest_admittance(self) -> None:
        if hasattr(self.admittance, "reset"):
            self.admittance.reset()
        self._last_displacement = None
        self.velocity_command = np.zeros(6)

    def run(self, duration_s: float, realtime: bool = False) -> LatenessReport | None:
        return self.scheduler.run(duration_s, realtime)

