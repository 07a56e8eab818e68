"""Describing functions of the joint force laws, as CasADi expressions.

For a joint deflection with one harmonic, u = U_c cos(theta) + U_s sin(theta) of amplitude
A = sqrt(U_c^2 + U_s^2), the first harmonic of the joint force is

    F_1 = k_eq(A) u + k_diss(A, omega) du/dtheta,
    i.e. F_c = k_eq U_c + k_diss U_s,   F_s = k_eq U_s - k_diss U_c,

with k_eq the equivalent stiffness and k_diss the part in quadrature (the equivalent viscous
damping is k_diss / omega). This is exactly what the AFT of harmonic balance computes with one
harmonic and infinitely many samples, so HB {1} with these gains (``forces="describing"`` of
:class:`~casquealer.hb.HarmonicBalance`) is the exact HB {1} of a joint whose AFT is only piecewise
smooth in the unknowns (the elasto-slip joint): no sampling error, no kinks where a sample crosses
the slip threshold. Closed forms:

* polynomial joint (paper eq. 1): k_eq = kln + 3/4 knl A^2, k_diss = dln omega;
* elasto-slip joint, hysteretic Jenkins element: for A > FR/kt, with r = FR / (kt A) and the
  slip-onset angle theta* = 2 arcsin(sqrt r),
  k_eq = kt / (2 pi) g(2 theta*), k_diss = 4 FR / (pi A) (1 - r), g(x) = x - sin x;
* elasto-slip joint, memoryless eq. (2) as printed: k_eq = kt / pi g(2 arcsin r), the same k_diss;
* below the slip amplitude (A <= FR/kt) both elasto-slip laws stick: k_eq = kt, k_diss = 0;
* Coulomb slider (the limit kt -> infinity of both): k_eq = 0, k_diss = 4 FR / (pi A).

The numeric :func:`casquealer.jenkins.describing_function` documents the derivation.
"""

from __future__ import annotations

import math

import casadi as ca

from .errors import ParameterError
from .joints import CoulombSlider, ElastoSlipJoint, Joint, PolynomialJoint

__all__ = ["describing_gains", "has_describing_function", "slip_gains"]


def has_describing_function(joint: Joint) -> bool:
    """Whether :func:`describing_gains` knows the joint's law."""
    if isinstance(joint, (PolynomialJoint, CoulombSlider)):
        return True
    return isinstance(joint, ElastoSlipJoint) and joint.law in ("hysteretic", "memoryless")


def _g(x):
    return x - ca.sin(x)


def slip_gains(law: str, r, A, kt, FR, asin=ca.asin, sqrt=ca.sqrt, g=_g):
    """(k_eq, k_diss) of a slipping elasto-slip joint, r = FR / (kt A) in (0, 1] (module doc):
    the one closed form for CasADi (defaults) and numpy (``asin=np.arcsin, sqrt=np.sqrt`` and a
    cancellation-free ``g``, as :func:`casquealer.jenkins.describing_function` passes)."""
    if law == "hysteretic":
        k_eq = kt / (2.0 * math.pi) * g(4.0 * asin(sqrt(r)))
    else:
        k_eq = kt / math.pi * g(2.0 * asin(r))
    return k_eq, 4.0 * FR / (math.pi * A) * (1.0 - r)


def describing_gains(joint: Joint, A: ca.SX, omega: ca.SX, p) -> tuple[ca.SX, ca.SX]:
    """(k_eq, k_diss) of ``joint`` at deflection amplitude A and frequency omega (see module doc).

    ``p`` gives the joint's parameters by name. Raises ParameterError for a law without a
    closed form."""
    if isinstance(joint, PolynomialJoint):
        return p["kln"] + 0.75 * p["knl"] * A**2, p["dln"] * omega
    if isinstance(joint, CoulombSlider):
        return ca.SX(0.0), 4.0 * p["FR"] / (ca.pi * ca.fmax(A, 1e-300))
    if not has_describing_function(joint):
        raise ParameterError(f"no closed-form describing function for {joint.describe()}; use forces='aft'")
    kt, FR = p["kt"], p["FR"]
    a_lim = FR / kt
    slip = A > a_lim * (1.0 + 1e-12)  # at the slip amplitude itself the derivative is one-sided
    As = ca.if_else(slip, A, 2.0 * a_lim)  # a safe value where the joint sticks
    k_slip, d_slip = slip_gains(joint.law, a_lim / As, As, kt, FR)
    return ca.if_else(slip, k_slip, kt), ca.if_else(slip, d_slip, 0.0)
