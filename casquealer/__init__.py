"""casquealer: self-excited periodic solutions of friction-induced vibration models with joints.

The public API; the layers behind it (``docs/architecture.md``): ``core`` (errors, systems,
Newton, IPOPT, serialisation), ``models`` (joints, mechanical and brake models), ``continuation``
(the engine, options, special points, branches), ``equilibria`` (linear stability, Hopf points
and curves), ``periodic`` (orbits, harmonic balance, collocation, shooting, Floquet),
``front_door`` (:func:`continuation`), ``analysis`` (bifurcations, fold curves, risk maps), ``reports``,
``studies``, ``cli``.
"""

import os as _os
import sys as _sys
import types as _types

# casquealer's linear algebra is many small dense solves, where BLAS threads only add
# synchronisation (benchmarks/README.md): one thread unless the user chose otherwise; it can
# only take effect before numpy is first imported.
if "numpy" not in _sys.modules:
    _os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from casquealer.core.version import __version__  # noqa: E402

#: public name -> the module that defines it; imported on first use (PEP 562), so that
#: ``import casquealer`` and the command line start fast
_PUBLIC = {
    "CasquealerError": "casquealer.core.errors",
    "ConvergenceError": "casquealer.core.errors",
    "ParameterError": "casquealer.core.errors",
    "FirstOrderSystem": "casquealer.core.system",
    "System": "casquealer.core.system",
    "Joint": "casquealer.models.joints.base",
    "PolynomialJoint": "casquealer.models.joints.polynomial",
    "ElastoSlipJoint": "casquealer.models.joints.elasto_slip",
    "CoulombSlider": "casquealer.models.joints.coulomb",
    "JointAttachment": "casquealer.models.mechanical",
    "MechanicalModel": "casquealer.models.mechanical",
    "BrakeModel": "casquealer.models.brake",
    "EmbeddedBrakeModel": "casquealer.models.brake",
    "MatrixModel": "casquealer.models.matrix_model",
    "MatrixJoint": "casquealer.models.matrix_model",
    "BautinOscillator": "casquealer.models.oscillators",
    "SelfExcitedOscillator": "casquealer.models.oscillators",
    "VanDerPol": "casquealer.models.oscillators",
    "named_model": "casquealer.models.catalog",
    "register_model_class": "casquealer.models.catalog",
    "smoothed": "casquealer.models.smoothing",
    "ContinuationOptions": "casquealer.continuation.options",
    "SpecialPoint": "casquealer.continuation.results",
    "Branch": "casquealer.continuation.branch",
    "PointOnBranch": "casquealer.continuation.branch",
    "Sweep": "casquealer.equilibria.linear",
    "eigen": "casquealer.equilibria.linear",
    "eigenvalues": "casquealer.equilibria.linear",
    "joint_strain_ev": "casquealer.equilibria.linear",
    "sweep": "casquealer.equilibria.linear",
    "Equilibrium": "casquealer.equilibria.equilibrium",
    "equilibrium": "casquealer.equilibria.equilibrium",
    "EquilibriumBranch": "casquealer.equilibria.branch",
    "continue_equilibrium": "casquealer.equilibria.branch",
    "HopfPoint": "casquealer.equilibria.hopf",
    "CEAResult": "casquealer.equilibria.complex_eigenvalues",
    "ComplexMode": "casquealer.equilibria.complex_eigenvalues",
    "complex_eigenvalues": "casquealer.equilibria.complex_eigenvalues",
    "cea_hopf_points": "casquealer.equilibria.complex_eigenvalues",
    "hopf_points": "casquealer.equilibria.hopf_search",
    "HopfCurve": "casquealer.equilibria.hopf_curve",
    "hopf_curve": "casquealer.equilibria.hopf_curve",
    "hopf_curves": "casquealer.equilibria.hopf_curve",
    "PeriodicOrbit": "casquealer.periodic.orbit",
    "FloquetResult": "casquealer.periodic.floquet",
    "MultiplierCrossing": "casquealer.periodic.floquet",
    "classify_multiplier_crossing": "casquealer.periodic.floquet",
    "floquet_multipliers": "casquealer.periodic.monodromy",
    "orbit_from_samples": "casquealer.periodic.simulate",
    "simulate": "casquealer.periodic.simulate",
    "steady_state_orbit": "casquealer.periodic.simulate",
    "HarmonicBalance": "casquealer.periodic.hb.method",
    "HBEquations": "casquealer.periodic.hb.equations",
    "CondensedHBEquations": "casquealer.periodic.hb.condensed",
    "ExactJenkinsHB": "casquealer.periodic.hb.jenkins_exact",
    "Collocation": "casquealer.periodic.collocation.method",
    "CollocationEquations": "casquealer.periodic.collocation.equations",
    "adapt_mesh": "casquealer.periodic.collocation.mesh",
    "epsilon_homotopy": "casquealer.periodic.collocation.homotopy",
    "periodic_orbit": "casquealer.periodic.orbit_solver",
    "event_driven_orbit": "casquealer.periodic.shooting.event_orbit",
    "find_periodic_orbits": "casquealer.periodic.discovery",
    "continuation": "casquealer.front_door",
    "continue_collocation": "casquealer.front_door",
    "continue_hb": "casquealer.front_door",
    "continue_hb_exact": "casquealer.front_door",
    "confirm_by_simulation": "casquealer.analysis.bifurcation",
    "locate_stability_changes": "casquealer.analysis.bifurcation",
    "switch_branch": "casquealer.analysis.bifurcation",
    "FoldCurve": "casquealer.analysis.fold_curve",
    "continue_folds": "casquealer.analysis.fold_curve",
    "risk_map": "casquealer.analysis.risk_map",
    "RiskMap": "casquealer.analysis.risk_map",
    "MapProblem": "casquealer.analysis.risk_map",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    try:
        module = _PUBLIC[name]
    except KeyError:
        raise AttributeError(f"module 'casquealer' has no attribute {name!r}") from None
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))


class _Package(_types.ModuleType):
    """The package module: a public name that is also a subpackage's (``cq.continuation``, the front
    door, and ``casquealer.continuation``, the engine's package) stays the public function when the
    import system would bind the subpackage to it (``import casquealer.continuation.x`` still works
    through ``sys.modules``)."""

    def __setattr__(self, name, value):
        if name in _PUBLIC and isinstance(value, _types.ModuleType):
            return
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
