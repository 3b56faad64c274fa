"""The conic LMI path (Clarabel's data built directly) against cvxpy's own canonicalisation and solve,
and the certified gamma against the values of the cvxpy path (docs/synthesis.md, sec. 6)."""

from __future__ import annotations

import math
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

cp = pytest.importorskip("cvxpy")
clarabel = pytest.importorskip("clarabel")

from suspension import analysis as an
from suspension.errors import InfeasibleDesignError
from suspension.params import HydraulicActuator, QuarterCar, Uncertainty
from suspension.synthesis import design_master
from suspension.synthesis.affine import svec_index
from suspension.synthesis.blocks import BUILDERS, CvxpyOps, NumpyOps, delay_scalars, gain_from_variables, make_variables
from suspension.synthesis.conic import GUESS_MARGIN, SETTINGS, ConicLMIProblem
from suspension.synthesis.scaling import Scaling

CAR, ACT, UNC = QuarterCar(), HydraulicActuator(), Uncertainty()
MODELS = [an.linear_model(CAR, ACT, ms, mu) for ms, mu in UNC.vertices(CAR)]

#: The certified gamma [1/s] of the cvxpy path (the package before the conic path), at the seed's
#: spec, 1..8 ms; None: no certificate. benches/gamma_curve.py checks all 16 points.
CURVE_CVXPY = {
    "seed": [6.0577874979234965, 7.734427862246857, None, None, None, None, None, None],
    "wirtinger": [5.741546497265083, 5.712564065771957, 5.714570714588594, 5.7379302361252496,
                  5.807396407569769, 6.052523262281716, 6.719388630211994, 7.913232690853835],
}  # fmt: skip


def scaled(tau: float):
    sc = Scaling.for_plants(MODELS, 1500.0, t0=tau)
    return sc, [sc.plant(m) for m in MODELS], 1500.0 / sc.su


def test_svec_convention_of_clarabel():
    """Clarabel's PSD cone: the upper triangle by columns, off-diagonals times sqrt 2. max t s.t.
    M - t I >= 0 is lambda_min(M) only with the right order and scale (M has distinct off-diagonals)."""
    ii, jj, w = svec_index(3)
    assert list(zip(ii, jj)) == [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)]
    M = np.array([[2.0, 0.3, -0.1], [0.3, 1.5, 0.7], [-0.1, 0.7, 1.2]])
    st = clarabel.DefaultSettings()
    st.verbose = False
    A = sp.csc_matrix((np.eye(3)[ii, jj] * w).reshape(-1, 1))  # s = svec(M - t I) = b - A t
    sol = clarabel.DefaultSolver(
        sp.csc_matrix((1, 1)), np.array([-1.0]), A, M[ii, jj] * w, [clarabel.PSDTriangleConeT(3)], st
    ).solve()
    assert sol.x[0] == pytest.approx(np.linalg.eigvalsh(M)[0], abs=1e-7)


@pytest.mark.parametrize("method,tau", [("wirtinger", 0.005), ("seed", 0.002), ("brl", 0.005)])
def test_rows_rebuild_every_block(method, tau):
    """b - A x is svec(-sym(block(x)) - margin I), block by block, for a random x (numpy builder as reference)."""
    _, plants, umax = scaled(tau)
    p = ConicLMIProblem(method, plants, umax, 1.0)
    D = p.data(1.0)
    x = np.random.default_rng(1).standard_normal(p.layout.m)
    s = (D["b0"] - 1e-8 * D["diag"]) - D["A"] @ x
    off = 1
    sc = delay_scalars(method, 1.0)
    for name, M in BUILDERS[method](p.values(x), plants, sc, x[p.i_delta], umax, 1.0, NumpyOps):
        ii, jj, w = svec_index(M.shape[0])
        ref = (-(0.5 * (M + M.T)) - 1e-8 * np.eye(M.shape[0]))[ii, jj] * w
        assert np.allclose(s[off : off + len(ii)], ref, rtol=1e-12, atol=1e-12), name
        off += len(ii)
    assert off == D["A"].shape[0] and D["names"] == [
        n for n, _ in BUILDERS[method](p.values(x), plants, sc, 1.0, umax, 1.0, NumpyOps)
    ]


def _cvxpy_columns(prob, V: dict, delta, layout) -> np.ndarray:
    """The cvxpy column of each scalar of the conic layout: unpack x = 1..m through cvxpy's inverse chain."""
    data, chain, inv = prob.get_problem_data("CLARABEL")
    m = layout.m
    inv[-1].solver_options = {}
    n_rows = data["A"].shape[0]
    raw = SimpleNamespace(
        status="Solved", x=np.arange(1, m + 1, dtype=float), z=np.zeros(n_rows), s=np.zeros(n_rows),
        obj_val=0.0, solve_time=0.0, iterations=0,
    )  # fmt: skip
    prob.unpack_results(raw, chain, inv)
    vals = {k: np.atleast_2d(v.value) for k, v in V.items()} | {"delta": np.array([[delta.value]])}
    col = np.zeros(m, int)
    for name, (off, (r, c), sym) in layout.spec.items():
        if sym:
            ii, jj, _ = svec_index(r)
        else:
            ii, jj = np.divmod(np.arange(r * c), c)
        col[off : off + len(ii)] = np.rint(vals[name][ii, jj]).astype(int) - 1
    assert sorted(col) == list(range(m)), "not a permutation"
    return col


@pytest.mark.parametrize("method,tau", [("wirtinger", 0.003), ("wirtinger", 0.008), ("seed", 0.002)])
def test_same_problem_gamma_and_K_as_a_fresh_cvxpy_build(method, tau):
    """The min-gamma problem of the one-solve scheme (every block <= -t_g I) built by cvxpy from the same
    builders: the data are equal after the column map; gamma (the extrapolated guess times 1 + rtol) agrees
    to 1e-6; K to 1e-6 when Clarabel gets the conic data in cvxpy's column order (in another order the
    solver's path moves K on the flat min-gamma face by up to ~4e-4). The seed method's min-gamma solve at
    2 ms ends inaccurate (docs/synthesis.md): there the column order alone moves the guess by up to 7e-5
    (clarabel 0.11.1), so the guess is held to 1e-4, the target of the certified gamma, and the
    same-problem claim to 1e-6 is checked in cvxpy's column order, where the two solves are the same."""
    sc, plants, umax = scaled(tau)
    p0 = plants[0]
    V = make_variables(cp, method, p0.A.shape[0], p0.B.shape[1], p0.B1.shape[1], len(plants))
    delta = cp.Variable(name="delta")
    cons = [delta >= 0.0]
    for _name, M in BUILDERS[method](V, plants, delay_scalars(method, 1.0), delta, umax, 1.0, CvxpyOps(cp)):
        cons.append(0.5 * (M + M.T) << -GUESS_MARGIN * np.eye(M.shape[0]))
    prob = cp.Problem(cp.Minimize(delta), cons)
    fast = ConicLMIProblem(method, plants, umax, 1.0)
    D, L = fast.data(1.0), fast.layout
    col = _cvxpy_columns(prob, V, delta, L)
    data, _, _ = prob.get_problem_data("CLARABEL")
    A = np.zeros_like(D["A"].toarray())
    A[:, col] = D["A"].toarray()
    b = D["b0"] - GUESS_MARGIN * D["diag"]
    assert np.array_equal(A, data["A"].toarray()) and np.array_equal(b, data["b"])
    assert np.array_equal(data["c"][col], D["q"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob.solve(solver="CLARABEL", **SETTINGS)
    tr = sum(float(np.trace(c.dual_value)) for c in cons[1:])
    g_cvx = math.sqrt(float(delta.value) - (GUESS_MARGIN - 1e-8) * tr) * (1 + 1e-3)
    K_cvx = sc.unscale_gain(gain_from_variables(method, {k: np.array(v.value, float) for k, v in V.items()}))
    g_fast = math.sqrt(fast.guess(1.0)) * (1 + 1e-3)
    assert g_fast == pytest.approx(g_cvx, rel=1e-6 if method == "wirtinger" else 1e-4)
    # the conic data in cvxpy's column order: the input cvxpy gives Clarabel
    st = clarabel.DefaultSettings()
    st.verbose = False
    for k, v in SETTINGS.items():
        setattr(st, k, v)
    q = np.zeros(L.m)
    q[col] = D["q"]
    sol = clarabel.DefaultSolver(sp.csc_matrix((L.m, L.m)), q, sp.csc_matrix(A), b, D["cones"], st).solve()
    K_perm = sc.unscale_gain(gain_from_variables(method, fast.values(np.asarray(sol.x)[col])))
    assert np.asarray(sol.x)[col[fast.i_delta]] == pytest.approx(float(delta.value), rel=1e-6)
    assert np.allclose(K_perm, K_cvx, rtol=1e-6, atol=0)


@pytest.mark.parametrize("method,ms", [("wirtinger", 1), ("wirtinger", 5), ("wirtinger", 8), ("seed", 1), ("seed", 2)])
def test_curve_points_agree_with_the_cvxpy_path(method, ms):
    """A subset of the 16-point gamma-against-delay curve (all of it: benches/gamma_curve.py), 1e-4 relative."""
    ref = CURVE_CVXPY[method][ms - 1]
    d = design_master(delay=ms * 1e-3, method=method, verify=False, search_delay=False)
    assert d.gamma == pytest.approx(ref, rel=1e-4)


def test_seed_has_no_certificate_from_3ms():
    with pytest.raises(InfeasibleDesignError):
        design_master(delay=0.003, method="seed", verify=False, search_delay=False)


def test_one_solve_design_is_verified_with_the_cvxpy_gamma():
    """The default (conic, one solve) design: one Clarabel solve, status optimal, the cvxpy path's gamma;
    its K is another point of the same certified set, and passes every check."""
    d = design_master(delay=0.005, method="wirtinger")
    ref = design_master(delay=0.005, method="wirtinger", backend="cvxpy")
    assert d.status == "optimal" and d.verification.passed and d.lmi_margin < 0
    assert d.gamma == pytest.approx(ref.gamma, rel=1e-6)
    assert np.allclose(d.K, ref.K, rtol=0.06)  # not the same point (docs/synthesis.md, sec. 6)
    two = design_master(delay=0.005, method="wirtinger", backend="conic-2", verify=False)
    assert np.allclose(two.K, ref.K, rtol=5e-3)  # the two-solve scheme on the conic data: the cvxpy K


def test_backend_choice_is_checked():
    with pytest.raises(ValueError, match="backend"):
        design_master(delay=0.002, backend="nope")
    with pytest.raises(ValueError, match="CLARABEL"):
        design_master(delay=0.002, backend="conic", solver="SCS")


class _FlakyClarabel:
    """Clarabel whose solver raises on the calls listed (counted from 1), else the real one."""

    def __init__(self, fail):
        self.fail, self.calls = set(fail), 0

    def __getattr__(self, name):  # the cones and the settings: Clarabel's own
        return getattr(clarabel, name)

    def DefaultSolver(self, *a):
        self.calls += 1
        if self.calls in self.fail:
            raise RuntimeError("a numerical failure")
        return clarabel.DefaultSolver(*a)


def test_a_solver_error_is_tried_again_and_never_taken_for_infeasibility(monkeypatch):
    # issue 23: an infeasibility verdict quoted {'solver_error': 1, 'optimal': 1}
    from suspension.synthesis import conic

    ref = design_master(delay=0.005, method="wirtinger")
    flaky = _FlakyClarabel({1})
    monkeypatch.setattr(conic, "_clarabel", lambda: flaky)
    d = design_master(delay=0.005, method="wirtinger")
    # the first call failed; its retry (more iterations and regularisation) is the solve
    assert flaky.calls >= 2 and d.gamma == pytest.approx(ref.gamma, rel=1e-5) and d.verification.passed
    # a point that fails twice is inconclusive: the verdict says what each status meant and that it
    # is not a proof
    monkeypatch.setattr(conic, "_clarabel", lambda: _FlakyClarabel({2, 3}))  # a point of the delay search
    with pytest.raises(InfeasibleDesignError) as e:
        design_master(delay=0.003, method="seed", verify=False)  # its delay search solves more points
    msg = str(e.value)
    assert "solver_error (the solver failed twice: no evidence either way)" in msg
    assert "1 of " in msg and "not a proof of infeasibility" in msg
