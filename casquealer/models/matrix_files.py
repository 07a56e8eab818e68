"""Structural matrices from files and their checks: Matrix Market (``.mtx``, the format finite-element
codes export, read by :func:`scipy.io.mmread`) and ``.npz`` (a scipy sparse matrix saved with
:func:`scipy.sparse.save_npz`, or a NumPy archive of named arrays/matrices), and the checks every
matrix model's matrices pass (square, one size n, finite, M symmetric with a positive diagonal).

A model given as files is described by a JSON manifest (:func:`read_manifest`)::

    {"M": "M.mtx", "K": "K.mtx", "D": "D.mtx", "G": null, "N": "N.mtx",
     "joints": [{"law": "PolynomialJoint", "dofs": [12, 40]}, {"law": "PolynomialJoint", "vector": "a.mtx"}],
     "params": {"kln": 10.0}, "derivatives": {"kx": {"K": "dK_dkx.mtx"}}, "defaults": {"kx": 11.0}}

paths relative to the manifest's folder.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import scipy.sparse as sp

from casquealer.core.errors import CasquealerError, ParameterError

__all__ = ["MATRIX_NAMES", "read_matrix", "read_vector", "as_sparse", "checked_matrices", "read_manifest",
           "write_manifest"]

#: the structural matrices of paper eq. (3): mass, damping, gyroscopic, stiffness, circulatory
MATRIX_NAMES = ("M", "D", "G", "K", "N")


def read_matrix(path: str | Path, name: str = "matrix") -> sp.csc_matrix:
    """A sparse matrix from a Matrix Market (``.mtx``, ``.mtx.gz``) or ``.npz`` file (a scipy sparse
    matrix, or an archive with one array, or with one named ``name``)."""
    path = Path(path)
    if not path.is_file():
        raise CasquealerError(f"{name}: no such file {str(path)!r}")
    suffixes = "".join(path.suffixes[-2:]).lower()
    try:
        if suffixes.endswith(".mtx") or suffixes.endswith(".mtx.gz"):
            import scipy.io

            value: Any = scipy.io.mmread(str(path))
        elif suffixes.endswith(".npz"):
            try:
                value = sp.load_npz(str(path))
            except (ValueError, KeyError):
                with np.load(str(path), allow_pickle=False) as archive:
                    keys = list(archive.keys())
                    if name in keys:
                        value = archive[name]
                    elif len(keys) == 1:
                        value = archive[keys[0]]
                    else:
                        raise CasquealerError(f"{name}: {str(path)!r} holds {', '.join(keys)}; none is named {name!r}") from None
        else:
            raise CasquealerError(f"{name}: {str(path)!r} is neither a Matrix Market (.mtx) nor a .npz file")
    except CasquealerError:
        raise
    except Exception as exc:  # the readers' own errors on a damaged file
        raise CasquealerError(f"{name}: cannot read {str(path)!r}: {exc}") from None
    return as_sparse(value, name)


def read_vector(path: str | Path, name: str = "vector") -> np.ndarray:
    """A vector (a one-column or one-row matrix) from a file of :func:`read_matrix`."""
    A = read_matrix(path, name)
    if 1 not in A.shape:
        raise CasquealerError(f"{name}: {str(path)!r} holds a {A.shape[0]} x {A.shape[1]} matrix, not a vector")
    return np.asarray(A.toarray(), float).ravel()


def as_sparse(value: Any, name: str = "matrix") -> sp.csc_matrix:
    """A real CSC matrix of ``value`` (a scipy sparse matrix or anything :func:`numpy.asarray` takes)."""
    try:
        A = sp.csc_matrix(value if sp.issparse(value) else np.atleast_2d(np.asarray(value)))
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} is not a matrix: {exc}") from None
    if np.iscomplexobj(A.data):
        raise ParameterError(f"{name} must be real, it has complex entries")
    A = A.astype(float)
    A.sum_duplicates()
    return A


def checked_matrices(matrices: Mapping[str, Any], symmetry_tol: float = 1e-10) -> dict[str, sp.csc_matrix]:
    """The structural matrices as CSC matrices of one size n, checked: M and K required; every matrix
    square, n x n and finite; M symmetric (|M - M^T| <= symmetry_tol * |M|, entrywise maximum)
    with a positive diagonal. Missing D, G, N are zero. Raises ParameterError naming the matrix."""
    if matrices.get("M") is None or matrices.get("K") is None:
        raise ParameterError("a matrix model needs at least M and K")
    out: dict[str, sp.csc_matrix] = {}
    n = None
    for name in MATRIX_NAMES:
        if matrices.get(name) is None:
            continue
        A = as_sparse(matrices[name], name)
        if A.shape[0] != A.shape[1]:
            raise ParameterError(f"{name} must be square, got shape {A.shape[0]} x {A.shape[1]}")
        if n is None:
            n = A.shape[0]
        elif A.shape[0] != n:
            raise ParameterError(f"{name} is {A.shape[0]} x {A.shape[1]} but M is {n} x {n}: all matrices must have "
                                 f"the same size")
        if not np.all(np.isfinite(A.data)):
            bad = int(np.count_nonzero(~np.isfinite(A.data)))
            raise ParameterError(f"{name} has {bad} non-finite entries (NaN or inf)")
        out[name] = A
    assert n is not None
    if n == 0:
        raise ParameterError("the matrices are empty (0 x 0)")
    M = out["M"]
    scale = float(abs(M).max()) if M.nnz else 0.0
    asym = float(abs(M - M.T).max()) if M.nnz else 0.0
    if asym > symmetry_tol * max(scale, 1e-300):
        raise ParameterError(f"M must be symmetric: max |M - M^T| = {asym:.3g} (max |M| = {scale:.3g})")
    diag = M.diagonal()
    if np.any(diag <= 0):
        k = int(np.flatnonzero(diag <= 0)[0])
        raise ParameterError(f"M must have a positive diagonal (a mass on every DOF); M[{k}, {k}] = {diag[k]:g}")
    for name in MATRIX_NAMES:
        out.setdefault(name, sp.csc_matrix((n, n)))
    return out


def read_manifest(path: str | Path) -> dict:
    """The content of a model manifest (module docstring) with its matrices and joint vectors read:
    ``{"matrices": {...}, "joints": [{"law": ..., "dofs"/"vector": ...}], "params": {...},
    "derivatives": {param: {matrix name: csc}}, "defaults": {param: value}, "source": path}``."""
    path = Path(path)
    if not path.is_file():
        raise CasquealerError(f"no such model file {str(path)!r}")
    try:
        spec = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CasquealerError(f"{str(path)!r} is not a JSON model manifest: {exc}") from None
    if not isinstance(spec, dict):
        raise CasquealerError(f"{str(path)!r}: a model manifest is a JSON object with M, K, ... and joints")
    unknown = set(spec) - {*MATRIX_NAMES, "joints", "params", "derivatives", "defaults", "f_ext", "dof_names"}
    if unknown:
        raise CasquealerError(f"{str(path)!r}: unknown entries {', '.join(sorted(unknown))}")
    folder = path.parent

    def file(entry, what):
        if not isinstance(entry, str):
            raise CasquealerError(f"{str(path)!r}: {what} must be a file name, got {entry!r}")
        return folder / entry

    matrices = {k: read_matrix(file(spec[k], k), k) for k in MATRIX_NAMES if spec.get(k) is not None}
    joints = []
    for i, j in enumerate(spec.get("joints", [])):
        if not isinstance(j, dict):
            raise CasquealerError(f"{str(path)!r}: joint {i} must be an object with law and dofs or vector")
        j = dict(j)
        if "vector" in j:
            j["vector"] = read_vector(file(j["vector"], f"joint {i} vector"), f"joint {i} vector")
        joints.append(j)
    derivatives = {}
    for p, mats in (spec.get("derivatives") or {}).items():
        if not isinstance(mats, dict):
            raise CasquealerError(f"{str(path)!r}: derivatives of {p!r} must map matrix names to files")
        derivatives[p] = {k: read_matrix(file(v, f"d{k}/d{p}"), f"d{k}/d{p}") for k, v in mats.items()}
    f_ext = None if spec.get("f_ext") is None else read_vector(file(spec["f_ext"], "f_ext"), "f_ext")
    return {"matrices": matrices, "joints": joints, "params": dict(spec.get("params") or {}),
            "derivatives": derivatives, "defaults": dict(spec.get("defaults") or {}), "f_ext": f_ext,
            "dof_names": spec.get("dof_names"), "source": str(path.resolve())}


def write_manifest(folder: str | Path, matrices: Mapping[str, sp.spmatrix], joints: list[dict],
                   params: Mapping[str, float], derivatives: Mapping[str, Mapping[str, sp.spmatrix]],
                   defaults: Mapping[str, float], f_ext: np.ndarray | None = None,
                   dof_names: list[str] | None = None) -> Path:
    """Write the matrices (``.npz``), the joints' vectors and ``model.json`` (module docstring) into
    ``folder``; joints are records ``{"law": ..., "vector": sparse n x 1}``. Returns the manifest's path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    spec: dict[str, Any] = {}
    for name, X in matrices.items():
        if X is not None and sp.csc_matrix(X).nnz:
            sp.save_npz(folder / f"{name}.npz", sp.csc_matrix(X))
            spec[name] = f"{name}.npz"
    spec["joints"] = []
    for i, j in enumerate(joints):
        rec = {k: v for k, v in j.items() if k != "vector"}
        sp.save_npz(folder / f"joint{i}.npz", sp.csc_matrix(j["vector"]))
        spec["joints"].append(dict(rec, vector=f"joint{i}.npz"))
    spec["params"] = {k: float(v) for k, v in params.items()}
    spec["defaults"] = {k: float(v) for k, v in defaults.items()}
    spec["derivatives"] = {}
    for p, mats in derivatives.items():
        spec["derivatives"][p] = {}
        for name, X in mats.items():
            sp.save_npz(folder / f"d{name}_d{p}.npz", sp.csc_matrix(X))
            spec["derivatives"][p][name] = f"d{name}_d{p}.npz"
    if f_ext is not None and np.any(f_ext):
        sp.save_npz(folder / "f_ext.npz", sp.csc_matrix(np.asarray(f_ext, float)[:, None]))
        spec["f_ext"] = "f_ext.npz"
    if dof_names is not None:
        spec["dof_names"] = list(dof_names)
    path = folder / "model.json"
    path.write_text(json.dumps(spec, indent=1))
    return path
