"""The one error type of `lfd`: bad input, named by field and rule; and the check most inputs share."""

import numpy as np


class LfdInputError(ValueError):
    """Invalid data, parameters or files; the message names the field and the rule it broke."""


class ConvergenceWarning(UserWarning):
    """A fit stopped at its iteration limit before meeting its tolerance: the result is usable but
    may be improved by more iterations (scikit-learn's ConvergenceWarning, for `lfd`)."""


def finite_array(values, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only float copy of values, which must have `shape` and be finite."""
    try:
        array = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise LfdInputError(f"{name}: must be an array of numbers of shape {shape}") from None
    if array.shape != shape:
        raise LfdInputError(f"{name}: must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise LfdInputError(f"{name}: must be finite")
    array.flags.writeable = False
    return array
