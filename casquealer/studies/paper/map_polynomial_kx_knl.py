"""Squeal-risk map of the polynomial joint over kx and knl (paper Figs. 5 and 6 in one plane).

The Hopf points in kx (near 7.6 and 32.3, Fig. 6) do not depend on the cubic stiffness knl (it does
not enter the linearisation): the cells between them are linearly unstable for every knl. For
knl > 0 both Hopf bifurcations are subcritical and the stable large-amplitude branch reaches
beyond them to folds near kx = 7 and 33 (Fig. 6): thin "hidden squeal" bands; for knl < 0 they are
supercritical (Fig. 5a). The grid avoids knl = 0 (a linear joint: a vertical branch).

``casquealer map map_polynomial_kx_knl [--n 12 12] [--scheduler tcp://...]`` computes it;
``casquealer run map_polynomial_kx_knl [--quick]`` too (a local Dask cluster, quick: 8 x 8 cells).
"""

from casquealer.analysis.risk_map import MapProblem
from casquealer.models.brake import BrakeModel
from casquealer.studies.study import map_study

MAP = MapProblem(BrakeModel.paper("polynomial"), ("kx", 3.0, 40.0, 40), ("knl", -5.0, 5.0, 40), {"dof": "x"})
PROBLEM = map_study("map_polynomial_kx_knl", "Squeal-risk map kx x knl, polynomial joint", MAP)
