"""The decorator that compiles the controller's hot loops (numba).

At 200 Hz the controller works on 3-vectors and 12x12 matrices, where numpy spends more
time dispatching each call than computing it. The kernels run the same arithmetic as
plain loops. They are compiled once per machine: `cache=True` keeps the machine code in
`__pycache__`, so a later process (a test, a sweep or search worker) only loads it.
No fastmath: the results must stay IEEE arithmetic, equal to the numpy formulation up to
the order of summation. A kernel's arguments are arrays, numbers and NamedTuples of them
(numba passes a NamedTuple as a struct), so a kernel takes its inputs as a few named groups.

Calling a kernel from Python, numba types each argument first: an array or a plain tuple of
arrays in C, a NamedTuple in Python, 1-3 µs each. So the kernels that Python calls every
control step take their groups as `plain` tuples and name them again inside (`Group(*group)`),
which compiles to nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

_F = TypeVar("_F", bound=Callable[..., Any])
_T = TypeVar("_T", bound=tuple[Any, ...])


def kernel(function: _F) -> _F:
    """Compile `function` in nopython mode, cached on disk."""
    return cast(_F, numba.njit(cache=True)(function))  # the dispatcher is called as the function it compiles


def plain(group: _T) -> _T:
    """A NamedTuple as the plain tuple a kernel called from Python takes (see the module's docstring); typed as
    the group, which the kernel rebuilds from it."""
    return cast(_T, tuple(group))
