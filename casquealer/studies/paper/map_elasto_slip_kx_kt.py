"""Squeal-risk map of the elasto-slip (Jenkins) joint over kx and kt (paper Figs. 8a and 10 in one plane).

At kx = 11 the equilibrium has Hopf points near kt = 4 and kt = 32 (Fig. 8a), both subcritical; at
kt = 60 it is linearly stable for every kx in [3, 50], yet an isola of periodic solutions lies
between folds near kx = 7 and kx = 33, its large-amplitude half stable (Fig. 10): cells there are
"hidden squeal". The rows (kt fixed) are continued in kx with HB {1} from their Hopf points and
from the periodic states simulations reach (the isola has no Hopf point).

``casquealer map map_elasto_slip_kx_kt [--n 12 12] [--scheduler tcp://...]`` computes it;
``casquealer run map_elasto_slip_kx_kt [--quick]`` too (a local Dask cluster, quick: 8 x 8 cells).
"""

from casquealer.analysis.risk_map import MapProblem
from casquealer.models.brake import BrakeModel
from casquealer.studies.study import map_study

#: kt = 60 (Fig. 10) is a row of the grid: 2.5 + 23 * 2.5
MAP = MapProblem(BrakeModel.paper("elasto-slip"), ("kx", 3.0, 50.0, 40), ("kt", 2.5, 100.0, 40), {"dof": "x"})
PROBLEM = map_study("map_elasto_slip_kx_kt", "Squeal-risk map kx x kt, elasto-slip joint", MAP)
