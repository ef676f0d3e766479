"""Robot drivers behind one interface (`Driver`): `sim` (MuJoCo, the default) and `udp` (a real
controller, packet format in PROTOCOL.md), plus the loopback controller the tests run."""
from .base import MODES, Command, Driver, DriverLost, RobotState

_LAZY = {"SimDriver": "sim", "UdpDriver": "udp", "LoopbackController": "loopback"}
__all__ = ["MODES", "Command", "Driver", "DriverLost", "RobotState", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
