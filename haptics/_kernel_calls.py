"""Calling the compiled kernels for less on the 1 kHz path: past numba's dispatcher, and with the
arrays that never move passed as one table of their addresses.

A call through numba's dispatcher resolves the type of every argument and unboxes every array: on
these machines about 0.3 us a call and 0.1 us an array, for the 16 calls and 140 arguments of a
session's tick (`benchmarks/session.py --parts` shows them inside each part).

- `entry(kernel, *example)`: the compiled entry point for the types of `example` (compiling the
  kernel, or loading numba's disk cache, now). It refuses a wrong dtype or a non-array as the
  dispatcher does (TypeError), but not an array of another number of dimensions or layout, so it
  is only for arguments whose types the caller itself fixes.
- `ArrayTable(arrays)`: the addresses and shapes of C-contiguous arrays that live as long as the
  table and are only ever written in place (MjData's buffers, a driver's state arrays). A kernel
  takes the table (`.addresses`, int64) and reads the arrays back with `f8_1(t, i)`, `f8_2`, `i8_1`
  and `i8_2`, in the order they were given.

With NUMBA_DISABLE_JIT=1 `entry` is the kernel itself, and the views are numpy's over the same
memory.
"""
from __future__ import annotations

import ctypes

import numpy as np
from numba import config, njit, types

ADDRESS, ROWS, COLUMNS = range(3)  # a table row


class ArrayTable:
    """The addresses and shapes of `arrays` (1-D or 2-D, C-contiguous, float64 or int64), kept
    alive with them and with `owner` (an MjData: its arrays do not keep it alive): a kernel's view
    of an array is only valid while its table is."""

    def __init__(self, arrays, owner=None):
        self.arrays, self.owner = tuple(arrays), owner
        self.addresses = np.zeros((len(self.arrays), 3), dtype=np.int64)
        for i, a in enumerate(self.arrays):
            if not isinstance(a, np.ndarray) or a.dtype not in (np.float64, np.int64) or a.ndim not in (1, 2) \
                    or not a.flags.c_contiguous:
                raise ValueError(f"array table: argument {i} must be a C-contiguous 1-D or 2-D float64 or int64 "
                                 f"array, got {getattr(a, 'dtype', type(a).__name__)} {getattr(a, 'shape', '')}")
            rows, columns = (a.shape[0], 1) if a.ndim == 1 else a.shape
            self.addresses[i] = a.ctypes.data, rows, columns


def entry(kernel, *example):
    """`kernel`'s compiled entry point for the argument types of `example` (called once here)."""
    kernel(*example)
    overloads = getattr(kernel, "overloads", None)
    if overloads is None:  # NUMBA_DISABLE_JIT: the plain function
        return kernel
    actual = tuple(kernel.typeof_pyval(a) for a in example)
    for formal, compiled in overloads.items():
        if len(formal) == len(actual) and all(map(_accepts, formal, actual)):
            return compiled.entry_point
    raise TypeError(f"{kernel.__name__}: no compiled signature takes {actual}")


def _accepts(formal, actual) -> bool:
    """Whether an argument typed `actual` is passed unchanged to a parameter typed `formal`."""
    if formal == actual:
        return True
    if isinstance(formal, types.Array) and isinstance(actual, types.Array):
        return (formal.dtype == actual.dtype and formal.ndim == actual.ndim and formal.layout in ("A", actual.layout)
                and (actual.mutable or not formal.mutable))
    return isinstance(formal, types.Float) and isinstance(actual, (types.Integer, types.Float))


if config.DISABLE_JIT:
    def _python_view(ctype, two_d: bool):
        def view(t, i):
            rows, columns = int(t[i, ROWS]), int(t[i, COLUMNS])
            flat = np.ctypeslib.as_array((ctype * (rows * columns)).from_address(int(t[i, ADDRESS])))
            return flat.reshape(rows, columns) if two_d else flat

        return view

    f8_1, f8_2 = _python_view(ctypes.c_double, False), _python_view(ctypes.c_double, True)
    i8_1, i8_2 = _python_view(ctypes.c_int64, False), _python_view(ctypes.c_int64, True)
else:
    import numba
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def _pointer(typingctx, address):
        """An int64 address as a pointer (for `numba.carray`)."""
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)

        return types.voidptr(address), codegen

    @njit(cache=True)
    def f8_1(t, i):
        """Array i of the table: a float64 vector."""
        return numba.carray(_pointer(t[i, ADDRESS]), (t[i, ROWS],), np.float64)

    @njit(cache=True)
    def f8_2(t, i):
        """Array i of the table: a float64 matrix."""
        return numba.carray(_pointer(t[i, ADDRESS]), (t[i, ROWS], t[i, COLUMNS]), np.float64)

    @njit(cache=True)
    def i8_1(t, i):
        """Array i of the table: an int64 vector."""
        return numba.carray(_pointer(t[i, ADDRESS]), (t[i, ROWS],), np.int64)

    @njit(cache=True)
    def i8_2(t, i):
        """Array i of the table: an int64 matrix."""
        return numba.carray(_pointer(t[i, ADDRESS]), (t[i, ROWS], t[i, COLUMNS]), np.int64)
