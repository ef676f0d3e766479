"""Small compiled calls (numba, cached on disk) for the haptic loop's glue and its passivity observers
(the ports' powers and the summed wrench in one call: `ports`).

Imported by `haptics.HapticLoop` and `haptics.PassivityObserver` on construction, so importing
`haptics` does not load numba. The arithmetic is the float math it replaces, operation for operation.
"""
from __future__ import annotations


import numpy as np
from numba import njit, types

from ._kernel_math import all_finite, rotation_into  # noqa: F401 (the loop's, from here)


@njit(cache=True)
def dot(f, v):
    """f . v for vectors of one length, summed in order."""
    acc = 0.0
    for i in range(f.shape[0]):
        acc += f[i] * v[i]
    return acc


_VEC = types.Array(types.float64, 1, "A", readonly=True)  # any float64 vector; anything else is a TypeError


@njit(types.Tuple((types.float64, types.float64, types.boolean))(_VEC, _VEC, _VEC, _VEC, types.float64[::1]),
      cache=True)
def ports(hand, contact, tool_velocity, twist, total):
    """total (6,) = hand + contact, and the powers at the loop's two ports, each summed in order as
    `dot` sums it: (contact[:3] . tool_velocity, hand[:3] . twist[:3]), and whether total is finite."""
    if hand.shape[0] != 6 or contact.shape[0] != 6 or tool_velocity.shape[0] != 3 or twist.shape[0] < 3:
        raise ValueError("hand and contact wrenches: must be 6 numbers, the tool velocity 3 and the twist 6")
    for i in range(6):
        total[i] = hand[i] + contact[i]
    contact_power = hand_power = 0.0
    for i in range(3):
        contact_power += contact[i] * tool_velocity[i]
        hand_power += hand[i] * twist[i]
    return contact_power, hand_power, all_finite(total)


def warm() -> None:
    """Compile (or load numba's disk cache) for the loop's argument types."""
    six, three = np.zeros(6), np.zeros(3)
    rotation_into(np.array([1.0, 0.0, 0.0, 0.0]), np.empty((3, 3)))
    all_finite(six)
    dot(three, three)
    ports(six, six, three, six, np.empty(6))
