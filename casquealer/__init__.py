"""casquealer: self-excited periodic solutions of friction-induced vibration models with joints."""

from .errors import CasquealerError, ConvergenceError, ParameterError
from .system import FirstOrderSystem, System
from .joints import ElastoSlipJoint, Joint, PolynomialJoint
from .mechanical import JointAttachment, MechanicalModel
from .brake import BrakeModel
from .vanderpol import VanDerPol
from .linear import HopfPoint, Sweep, eigen, eigenvalues, hopf_points, joint_strain_ev, sweep
from .hopf_curve import HopfCurve, hopf_curve, hopf_curves
from .branch import Branch, BranchPoint
from .periodic import continue_collocation, continue_hb
from .hb import HarmonicBalance
from .orbit import PeriodicOrbit
from .collocation import Collocation, CollocationProblem, adapt_mesh, periodic_orbit
from .floquet import FloquetResult, MultiplierCrossing, classify_multiplier_crossing, floquet_multipliers
from .simulate import orbit_from_samples, simulate, steady_state_orbit
from .bifurcation import StabilityChange, confirm_by_simulation, locate_stability_changes, switch_branch
from .discovery import find_periodic_orbits

__version__ = "0.1.0"
