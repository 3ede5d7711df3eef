"""Compiled kernels for the controller's hot loops (numba), and the small 3-vector helpers they share.

At 200 Hz the controller works on 3-vectors and 12x12 matrices, where numpy spends more
time dispatching each call than computing it. The kernels run the same arithmetic as
plain loops. They are compiled once per machine: `cache=True` keeps the machine code in
`__pycache__`, so a later process (a test, a sweep or search worker) only loads it.
No fastmath: the results must stay IEEE arithmetic, equal to the numpy formulation up to
the order of summation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np

_F = TypeVar("_F", bound=Callable[..., Any])


def kernel(function: _F) -> _F:
    """Compile `function` in nopython mode, cached on disk."""
    return cast(_F, numba.njit(cache=True)(function))  # the dispatcher is called as the function it compiles


@kernel
def matmul3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for 3x3 matrices (numba's @ goes through BLAS, which costs more at this size)."""
    out = np.empty((3, 3))
    matmul3_into(a, b, out)
    return out


@kernel
def matmul3_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a @ b for 3x3 matrices, without allocating; out must not be a or b."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@kernel
def matvec3(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """a @ v for a 3x3 matrix and a 3-vector."""
    out = np.empty(3)
    for i in range(3):
        out[i] = a[i, 0] * v[0] + a[i, 1] * v[1] + a[i, 2] * v[2]
    return out


@kernel
def cross3_kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors inside a kernel."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@kernel
def hat_kernel(w: np.ndarray) -> np.ndarray:
    """sim.control.rotation.hat inside a kernel: hat(w) @ v == cross(w, v)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
