"""Machine code for kernel modules, on demand (numba, cached on disk).

A kernel module holds plain numpy functions written in the part of numpy that numba
compiles, and names them in ``KERNELS`` (callees first) and ``LOOPS`` (a kernel compiled
from another function of the module, for operations numba lacks). :func:`compiled`
returns the same functions compiled, each calling the compiled versions of the others.
numba is imported on the first call only: runs that never ask for compiled kernels do
not pay its load (docs/performance.md has the measured cold start).
"""

from __future__ import annotations

import os
import sys
import types
import warnings

__all__ = ["compiled"]

_CACHE: dict = {}


def compiled(module) -> types.SimpleNamespace:
    """The kernels of ``module`` compiled with ``numba.njit(cache=True)``, by name."""
    got = _CACHE.get(module.__name__)
    if got is None:
        got = _CACHE[module.__name__] = _compile(module)
    return got


def _compile(module) -> types.SimpleNamespace:
    if "numba" not in sys.modules:
        # LLVM's level 1: small kernels compile much sooner and run as fast
        # (docs/performance.md); a level the user set is kept
        os.environ.setdefault("NUMBA_OPT", "1")
    import numba

    # layout hints printed while a kernel compiles on first use: the kernels' arrays are
    # a few dozen numbers, where copying one costs less than the hint
    warnings.filterwarnings("ignore", category=numba.NumbaPerformanceWarning)
    scope = dict(vars(module))  # the compiled kernels see each other under their names
    out = {}
    for name in module.KERNELS:
        f = getattr(module, module.LOOPS.get(name, name))
        g = types.FunctionType(f.__code__, scope, f.__name__, f.__defaults__, f.__closure__)
        g.__qualname__, g.__module__ = f.__qualname__, f.__module__
        out[name] = scope[name] = numba.njit(cache=True, error_model="numpy")(g)
    return types.SimpleNamespace(**out)
