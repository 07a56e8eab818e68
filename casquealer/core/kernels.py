"""Which path the numerical kernels run on: compiled by numba, or the pure-Python (numpy) code.

The hot loops of the structured solvers (the condensed collocation solve) have two
implementations giving the same results to rounding: numpy code, always available, and loops
compiled by numba (``pip install numba``; an optional dependency, no system compiler needed).
The environment variable ``CASQUEALER_KERNELS`` chooses:

* ``auto`` (default): compiled when numba imports, else pure Python;
* ``python``: always the numpy code;
* ``compiled``: numba, and an error if it is missing.

Compiled functions are cached on disk by numba (``cache=True``), so only the first run on a
machine pays the compilation.
"""

from __future__ import annotations

import os
from typing import Any, Callable

from casquealer.core.errors import ParameterError

__all__ = ["kernel_path", "compiled_kernels", "compile_kernel", "compile_module_kernels"]

_CHOICES = ("auto", "python", "compiled")


def _requested() -> str:
    value = os.environ.get("CASQUEALER_KERNELS", "auto").strip().lower() or "auto"
    if value not in _CHOICES:
        raise ParameterError(f"CASQUEALER_KERNELS must be one of {', '.join(_CHOICES)}, got {value!r}")
    return value


def _numba() -> Any:
    try:
        import numba
    except Exception:  # ImportError, or a numba that does not load with this numpy
        return None
    return numba


def compiled_kernels() -> bool:
    """Whether the compiled (numba) kernels are used, as ``CASQUEALER_KERNELS`` asks."""
    req = _requested()
    if req == "python":
        return False
    ok = _numba() is not None
    if req == "compiled" and not ok:
        raise ParameterError("CASQUEALER_KERNELS=compiled, but numba does not import: pip install numba")
    return ok


def kernel_path() -> str:
    """A one-line description of the path the kernels run on, for benchmark and report output."""
    if compiled_kernels():
        return f"compiled (numba {_numba().__version__})"
    return "pure-python (numpy)"


_COMPILED: dict[Callable, Callable] = {}


def compile_kernel(fn: Callable) -> Callable:
    """``numba.njit(cache=True)`` of ``fn``, made once per process (requires numba)."""
    out = _COMPILED.get(fn)
    if out is None:
        numba = _numba()
        if numba is None:
            raise ParameterError("compiled kernels need numba: pip install numba")
        out = _COMPILED[fn] = numba.njit(cache=True, nogil=True)(fn)
    return out


def compile_module_kernels(namespace: dict, functions) -> dict[str, Callable]:
    """Every function of ``functions`` compiled (:func:`compile_kernel`) and rebound under its name
    in ``namespace`` (a kernel module's ``globals()``): numba resolves a helper through the module's
    globals when it compiles a caller (at its first call), so the helpers must be compiled ones.
    Returns name -> compiled function."""
    out = {fn.__name__: compile_kernel(fn) for fn in functions}
    namespace.update(out)
    return out
