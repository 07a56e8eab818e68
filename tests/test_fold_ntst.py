"""The folds of the Fig. 6 kx collocation branch do not move with the mesh (issue 13, item 3).

Reference: AUTO-07p on the same model (polynomial joint, Table B.1; NCOL 4, tolerances 1e-10)
locates the folds at kx = 7.0021587107 and 32.996565024 at every NTST from 20 to 320
(``/work/shared/bench/auto07p``; printed to 11 digits, so +-5e-10 of rounding). With NCOL 4 the
discretisation error of the fold is far below 1e-9 from NTST 80 on, so the located folds at
NTST 80 and 320 must agree to 1e-9 and lie within rounding plus 1e-9 of AUTO's values.
"""

import pytest

import casquealer as cq

AUTO_FOLDS = (7.0021587107, 32.996565024)


@pytest.fixture(scope="module")
def folds_by_ntst(poly):
    hp = cq.hopf_points(poly, "kx", (3, 40))[0]
    out = {}
    for n in (80, 320):
        br = cq.continue_collocation(poly, "kx", start=hp, ntst=n, ncol=4, bounds=(3, 40), progress=False,
                                     stability=False)
        out[n] = (sorted(f.value for f in br.folds), br)
    return out


def test_both_folds_found_at_every_ntst(folds_by_ntst):
    # at NTST 320 the step over the upper fold also holds the branch point at kx = 32.9209 (the
    # determinant of [F_x; t^T W] changes sign in it): the fold must stay a fold, not a "vertex"
    for n, (folds, _) in folds_by_ntst.items():
        assert len(folds) == 2, (n, folds)


def test_fold_at_ntst_320_within_1e_9_of_ntst_80(folds_by_ntst):
    f80, f320 = folds_by_ntst[80][0], folds_by_ntst[320][0]
    for a, b in zip(f80, f320):
        assert abs(a - b) < 1e-9
    for n in (80, 320):
        for f, ref in zip(folds_by_ntst[n][0], AUTO_FOLDS):
            assert f == pytest.approx(ref, abs=1.5e-9)
