"""casquealer: self-excited periodic solutions of friction-induced vibration models with joints."""

import os as _os
import sys as _sys

# casquealer's linear algebra is many small dense solves (blocks of 12 to 120 unknowns), where BLAS
# threads only add synchronisation: measured 1.1x slower (collocation, N = 80) to 15x slower (HB
# {1,...,15} fold curves) with two OpenBLAS threads on a busy 2-core machine. One thread unless the
# user chose otherwise; it can only take effect before numpy is first imported.
if "numpy" not in _sys.modules:
    _os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .errors import CasquealerError, ConvergenceError, ParameterError
from .system import FirstOrderSystem, System
from .joints import CoulombSlider, ElastoSlipJoint, Joint, PolynomialJoint
from .mechanical import JointAttachment, MechanicalModel
from .brake import BrakeModel
from .vanderpol import BautinOscillator, SelfExcitedOscillator, VanDerPol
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
from .smoothing import epsilon_homotopy, smoothed
from .fold_curve import FoldCurve, continue_folds
from .jenkins_hb import ExactJenkinsHB, continue_hb_exact

__version__ = "0.1.0"
