"""Fast evaluation of CasADi functions: the buffer API into preallocated numpy arrays, and
compilation of point functions with the system C compiler.

:class:`BufferEvaluator` calls a ``casadi.Function`` through ``Function.buffer()``: inputs and
outputs are numpy arrays bound once, so an evaluation converts nothing (sparse outputs are their
nonzeros in CSC order). :func:`jit_map` generates C for a point function mapped over K points,
compiles it with the system C compiler (cached on disk by the hash of its source) and loads it as
a CasADi external: the default where a compiler works (``CASQUEALER_JIT=0`` keeps CasADi's virtual
machine, :func:`jit_requested`), with the same results bit for bit. Measurements:
``benchmarks/README.md``.
"""

from __future__ import annotations

import os

import casadi as ca
import numpy as np
import scipy.sparse as sp


# ------------------------------------------------------------------------------------------
# fast evaluation of CasADi functions into preallocated numpy buffers
# ------------------------------------------------------------------------------------------
class BufferEvaluator:
    """Evaluate a CasADi function with the buffer API (no DM conversions); outputs are the
    nonzeros (CSC order for sparse outputs)."""

    def __init__(self, f: ca.Function):
        self.f = f
        self.buf, self._ev = f.buffer()
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]  # casadi's stub lacks this form
        for i, r in enumerate(self.res):
            self.buf.set_res(i, memoryview(r))  # type: ignore[call-arg, arg-type]
        self.sparsity = [f.sparsity_out(i) for i in range(f.n_out())]

    def __call__(self, *args) -> list[np.ndarray]:
        for a, v in zip(self.args, args):
            a[:] = np.asarray(v, float).ravel()
        self._ev()
        return [r.copy() for r in self.res]

    def csc(self, k: int, nz: np.ndarray) -> sp.csc_matrix:
        s = self.sparsity[k]
        return sp.csc_matrix((nz, np.asarray(s.row()), np.asarray(s.colind())), shape=(s.size1(), s.size2()))


#: compiler flags of the point functions (no FMA contraction: the results stay those of CasADi's VM)
C_FLAGS = ("-O2", "-ffp-contract=off", "-shared", "-fPIC")


def jit_requested() -> bool:
    """Whether point functions are compiled to C (:func:`jit_map`): environment variable
    ``CASQUEALER_JIT`` unset, ``auto`` or ``1`` (compiled where a C compiler works, the default),
    ``0`` (never: CasADi's virtual machine)."""
    return os.environ.get("CASQUEALER_JIT", "auto").strip().lower() not in ("0", "false", "no", "off")


def jit_cache_dir() -> str:
    """Where compiled point functions are kept: ``$CASQUEALER_CACHE_DIR`` or ``~/.cache/casquealer``,
    subfolder ``point_functions`` (one shared library per generated source, named by its hash)."""
    root = os.environ.get("CASQUEALER_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "casquealer")
    return os.path.join(root, "point_functions")


def c_compiler() -> str | None:
    """The C compiler of :func:`jit_map`: ``$CC`` or ``cc`` on the PATH (None: none found)."""
    import shutil

    return shutil.which(os.environ.get("CC", "cc"))


def point_function_path() -> str:
    """A one-line description of how point functions are evaluated, for benchmark and report output."""
    if not jit_requested():
        return "CasADi virtual machine (CASQUEALER_JIT=0)"
    cc = c_compiler()
    return f"compiled C ({os.path.basename(cc)} {' '.join(C_FLAGS[:2])})" if cc else "CasADi virtual machine (no C compiler)"


def jit_map(y, p, outs, K: int) -> ca.Function | None:
    """The point function (y, p) -> outs mapped serially over K points, as C code compiled by the
    system C compiler (:data:`C_FLAGS`) and loaded as a CasADi external; None where that fails (no
    compiler, no writable folder, code CasADi cannot generate), and the caller keeps the function
    on CasADi's virtual machine. The shared library is kept in :func:`jit_cache_dir` under the hash
    of its source, compiler and flags, so each model structure is compiled once per machine; it is
    used only if it gives bitwise the interpreted function's outputs at a random point (checked at
    every load). Cost and gain: ``benchmarks/README.md``."""
    import hashlib
    import subprocess
    import tempfile

    cc = c_compiler()
    if cc is None:
        return None
    try:
        g = ca.Function("cq_point", [y, p], outs)
        f = g.map("cq_points", "serial", K, [1], [])
        cg = ca.CodeGenerator("cq_points.c", {"with_header": False})
        cg.add(f)
        code = cg.dump()
        key = hashlib.sha256("\n".join([code, cc, *C_FLAGS, str(getattr(ca, "__version__", ""))]).encode()).hexdigest()[:24]
        folder = jit_cache_dir()
        os.makedirs(folder, exist_ok=True)
        lib = os.path.join(folder, f"cq_{key}.so")
        if not os.path.exists(lib):
            with tempfile.TemporaryDirectory(dir=folder) as tmp:
                c_file, so = os.path.join(tmp, "cq_points.c"), os.path.join(tmp, "cq_points.so")
                with open(c_file, "w") as fh:
                    fh.write(code)
                subprocess.run([cc, *C_FLAGS, "-o", so, c_file], check=True, capture_output=True, timeout=120)
                os.replace(so, lib)  # atomic: another process may compile the same source beside us
        compiled = ca.external("cq_points", lib)
        rng = np.random.default_rng(0)
        args = [rng.uniform(0.5, 1.5, (y.numel(), K)), rng.uniform(0.5, 1.5, p.numel())]
        same = all(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
                   for a, b in zip(f(*args), compiled(*args)))
        return compiled if same else None
    except Exception:  # pragma: no cover - depends on the machine's compiler and file system
        return None
