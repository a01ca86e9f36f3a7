"""Input checks shared by the package: numpy arrays of the dtype the Rust side takes.

Real numeric input (floats, ints) is converted; anything else (strings, objects, complex
numbers, booleans) is a ``TypeError`` naming the argument. Shapes and finiteness are
checked in Rust, which names the row and column of a bad value.
"""

from __future__ import annotations

import numpy as np


def _as(x, name: str, dtype, kinds: str, what: str) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype.kind not in kinds:
        raise TypeError(f"{name} must hold {what}, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=dtype)


def as_f32(x, name: str) -> np.ndarray:
    """``x`` as a C-contiguous float32 array; ``TypeError`` unless it holds real numbers."""
    return _as(x, name, np.float32, "fiu", "real numbers (float or int)")


def as_f64(x, name: str) -> np.ndarray:
    """``x`` as a C-contiguous float64 array; ``TypeError`` unless it holds real numbers."""
    return _as(x, name, np.float64, "fiu", "real numbers (float or int)")


def as_i64(x, name: str) -> np.ndarray:
    """``x`` as a C-contiguous int64 array; ``TypeError`` unless it holds integers."""
    return _as(x, name, np.int64, "iu", "integers")


def as_bool(x, name: str) -> np.ndarray:
    """``x`` as a C-contiguous bool array (from bools or 0/1 numbers)."""
    a = np.asarray(x)
    if a.dtype.kind not in "biuf":
        raise TypeError(f"{name} must hold flags (bool or 0/1), got dtype {a.dtype}")
    return np.ascontiguousarray(a != 0 if a.dtype.kind != "b" else a, dtype=np.bool_)


def discrete_action(action, n: int) -> int:
    """A discrete action as an int; ``TypeError`` for non-integers (``1.5``, arrays of several)."""
    if isinstance(action, (bool, np.bool_)):
        raise TypeError(f"a Discrete({n}) action must be an integer, got {action!r}")
    if isinstance(action, (int, np.integer)):
        return int(action)
    a = np.asarray(action)
    if a.shape == () or a.shape == (1,):
        if a.dtype.kind in "iu":
            return int(a.reshape(()))
    raise TypeError(f"a Discrete({n}) action must be an integer, got {action!r}")
