"""Telerobotic demonstration (thesis ch. 3 and 6): the therapist's hand holds a haptic master
(`haptics.teleop`: an HD2-like `HapticMaster`, `Teleoperation` with its scaling and passivity
control) and the slave is on the task side, where the patient is.

    session = build(task, mode="demonstrate", demonstration="telerobotic")
    session.telerobot.master.position      # the master handle (m, master workspace)

Each scenario that supports it names its slave (`Scenario.slave_port()`):
- the drawer (ch. 6): the session's robot at the handle is the slave; it tracks the master's
  scaled motion through a coupling (its controller's pull towards the master-mapped position and
  velocity, thesis eq. 6.2 with the master's velocity as x'_{r,d}), and the drawer's and the
  patient's force on it is reflected to the master ("direct force reflection", Fig. 6.5);
- the bar (ch. 3): the slave holds the therapist's end of the bar; its height follows the master
  and the load on that end is fed back.

The therapist's intention is the scenario's (`SlavePort.intent`: where they want the slave, base
frame); their hand (`studio.session.humans.Hand`) pulls the master towards that intention mapped
into the master's workspace, and, when they watch the task on a screen (`visual_delay_s` > 0),
adds the slave's tracking error they saw that long ago (`visual_gain` of it).

Recorded with the session (`TELEROBOT_SIGNALS`): the master's position, velocity, the feedback
force its motors applied, the hand's force on it, the slave's target, the passivity observer's
energy and the controller's damping.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from haptics.teleop import HapticMaster, MasterDevice, PassivityControl, Teleoperation, TeleopScaling

from .humans import Abilities, Hand

DEMONSTRATIONS = ("kinesthetic", "telerobotic")
TELEROBOT_SIGNALS = (
    ("master.position", 3, "m"), ("master.velocity", 3, "m/s"), ("master.force", 3, "N"),
    ("master.hand_force", 3, "N"), ("teleop.slave_target", 3, "m"), ("teleop.energy", 1, "J"),
    ("teleop.passivity_damping", 1, "N*s/m"),
)


@dataclass(frozen=True)
class TelerobotSettings:
    """How the teleoperation is set up. position_scale: slave metres per master metre; force_scale:
    master newtons per slave newton (the thesis used neither: "one unused advantage of
    teleoperation is that workspace or force scaling is possible", ch. 6.7); passivity: the
    time-domain passivity controller on the feedback port; visual_delay_s / visual_gain: the
    therapist watches the task late on a screen and corrects that share of the error they saw."""

    position_scale: float = 1.0
    force_scale: float = 1.0
    passivity: bool = True
    visual_delay_s: float = 0.0
    visual_gain: float = 0.0
    device: MasterDevice = field(default_factory=MasterDevice)

    def check(self) -> None:
        if not self.position_scale > 0:
            raise ValueError("telerobot.position_scale: must be > 0")
        if not self.force_scale >= 0:
            raise ValueError("telerobot.force_scale: must be >= 0")
        if not (self.visual_delay_s >= 0 and self.visual_gain >= 0):
            raise ValueError("telerobot.visual_delay_s, visual_gain: must be >= 0")


class SlavePort(abc.ABC):
    """The task side of a telerobotic demonstration (one per scenario kind).

    anchor: the slave's position when the teleoperation engages (base frame);
    intent(t, x, v) -> (position, velocity) where the therapist wants the slave (base frame);
    load(session) -> the environment's force (3,) on the slave (base frame), for the feedback;
    drive(target, target_velocity, x, v) -> the force (3,) the slave puts on the robot's handle
    (zero when the slave is elsewhere, e.g. the bar's far end); position(x): the slave's position."""

    anchor: np.ndarray

    @abc.abstractmethod
    def intent(self, t, x, v):
        """See the class."""

    @abc.abstractmethod
    def load(self, session) -> np.ndarray:
        """See the class."""

    @abc.abstractmethod
    def drive(self, target, target_velocity, x, v) -> np.ndarray:
        """See the class."""

    @abc.abstractmethod
    def position(self, x) -> np.ndarray:
        """See the class."""


def default_hand(seed: int) -> Hand:
    """A therapist's hand on a stylus-like master handle (our estimates, as for `ScriptedHand`)."""
    return Hand(Abilities(max_force_n=40.0, noise_n=0.3), stiffness_n_per_m=400.0, damping_n_s_per_m=15.0,
                integral_per_s=2.0, seed=seed)


class Telerobot:
    """The master side of a telerobotic demonstration, stepped by the session every tick
    (`tick`), before the virtual patient chooses their force."""

    def __init__(self, port: SlavePort, dt: float, settings: TelerobotSettings | None = None, seed: int = 0):
        self.settings = settings or TelerobotSettings()
        self.settings.check()
        s = self.settings
        self.port, self.dt = port, dt
        self.master = HapticMaster(s.device)
        self.teleop = Teleoperation(TeleopScaling(position_scale=s.position_scale, force_scale=s.force_scale),
                                    compliance=None, passivity=PassivityControl() if s.passivity else None, dt=dt)
        self.anchor = np.asarray(port.anchor, float).copy()
        self.teleop.engage(self.master.position, self.master.rotation, self.anchor, np.eye(3))
        self.hand = default_hand(seed)
        self.hand_force = np.zeros(3)
        self.slave_target = self.anchor.copy()
        self.passivity_damping = 0.0
        self._seen = np.zeros((max(1, int(round(s.visual_delay_s / dt))), 3))  # errors on their way to the eye
        self._tick = 0
        self._row = np.zeros(sum(n for _, n, _ in TELEROBOT_SIGNALS))

    def to_master(self, slave_position) -> np.ndarray:
        """A slave position (base frame) in the master's workspace (the inverse of position forward)."""
        return (np.asarray(slave_position, float) - self.anchor) / self.settings.position_scale

    def tick(self, session, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """One tick: the hand moves the master, the slave follows, the load comes back. Returns the
        force the slave puts on the robot's handle this tick (base frame)."""
        s, master = self.settings, self.master
        intent, intent_v = self.port.intent(t, x, v)
        ref, ref_v = self.to_master(intent), np.asarray(intent_v, float) / s.position_scale
        if s.visual_gain:  # what the eye saw visual_delay_s ago, corrected by the hand now
            slot = self._tick % len(self._seen)
            seen = self._seen[slot].copy()
            self._seen[slot] = ref - self.to_master(self.port.position(x))
            ref = ref + s.visual_gain * seen
        self._tick += 1
        self.hand_force = self.hand.step(self.dt, master.position, master.velocity[:3], ref, ref_v)
        load = np.concatenate([self.port.load(session), np.zeros(3)])
        command = self.teleop.step(master.position, master.rotation, master.velocity, load)
        target_v = s.position_scale * master.velocity[:3]
        master.step(np.concatenate([self.hand_force, np.zeros(3)]), command.feedback_wrench, self.dt)
        self.slave_target, self.passivity_damping = command.slave_position, command.passivity_damping
        return self.port.drive(command.slave_position, target_v, x, v)

    def record_values(self, out: np.ndarray) -> None:
        """Write this tick's TELEROBOT_SIGNALS into `out` (their order)."""
        m = self.master
        np.concatenate((m.position, m.velocity[:3], m.feedback_applied[:3], self.hand_force, self.slave_target,
                        (self.teleop.observer.energy, self.passivity_damping)), out=out)


def make_telerobot(scenario, dt: float, settings: TelerobotSettings | None, seed: int) -> Telerobot:
    """The telerobot of a scenario that has a slave port; a clear error for one that has none."""
    port = scenario.slave_port()
    if port is None:
        raise ValueError(f"demonstration: a telerobotic demonstration needs a task whose goal has a slave side "
                         f"(drawer_open, bar_hold); {scenario.goal['type']!r} has none")
    return Telerobot(port, dt, settings, seed)
