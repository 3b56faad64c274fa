"""Tests of suspension.synthesis against independent references (Riccati bisection, analysis checks)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla

from suspension import analysis as an
from suspension import synthesis as sy
from suspension.controllers import SEED_K
from suspension.errors import DesignVerificationError, InfeasibleDesignError
from suspension.params import HydraulicActuator, QuarterCar, Uncertainty

CAR, ACT, UNC = QuarterCar(), HydraulicActuator(), Uncertainty()

# a small LTI plant with a regular state-feedback H-infinity problem:
# z = [C1 x; D12 u], C1' D12 = 0, D12' D12 = 1
A_T = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -0.5]])
B2_T = np.array([[0.0], [0.0], [1.0]])
B1_T = np.array([[0.0], [1.0], [0.3]])
C1_T = np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]])
D12_T = np.array([[0.0], [0.0], [1.0]])


def riccati_ok(gamma: float) -> bool:
    """gamma > gamma_opt iff the Hamiltonian of A'X + XA + X(B1B1'/g^2 - B2B2')X + C1'C1 = 0
    has no imaginary-axis eigenvalue and its stable subspace gives X = X' >= 0 (Doyle-Glover-Khargonekar-Francis)."""
    R = B1_T @ B1_T.T / gamma**2 - B2_T @ B2_T.T
    H = np.block([[A_T, R], [-C1_T.T @ C1_T, -A_T.T]])
    ev = np.linalg.eigvals(H)
    if np.min(np.abs(ev.real)) < 1e-9:
        return False
    T, Z, sdim = sla.schur(H, sort="lhp")
    n = A_T.shape[0]
    X1, X2 = Z[:n, :n], Z[n:, :n]
    if abs(np.linalg.det(X1)) < 1e-12:
        return False
    X = X2 @ np.linalg.inv(X1)
    X = 0.5 * (X + X.T)
    return bool(np.min(np.linalg.eigvalsh(X)) >= -1e-9)


def riccati_gamma_opt() -> float:
    lo, hi = 1e-3, 1e3
    assert riccati_ok(hi) and not riccati_ok(lo)
    for _ in range(80):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if riccati_ok(mid) else (mid, hi)
    return hi


@pytest.fixture(scope="module")
def gamma_opt() -> float:
    return riccati_gamma_opt()


@pytest.fixture(scope="module")
def generic_plant() -> sy.Plant:
    return sy.Plant.make(A_T, B2_T, B1_T, C1_T, D12_T)


def _check_generic(K, plant, tau, gamma):
    """Independent check of a generic design: stable and swept norm <= gamma."""
    A1 = plant.B @ K
    assert an.rightmost_root_dde(plant.A, A1, tau).real < 0
    h, _ = an.hinf_norm_dde(plant.A, A1, plant.B1, plant.C1, tau, plant.D1 @ K)
    assert h <= gamma * (1 + 1e-6)
    return h


def test_brl_matches_riccati_optimum(gamma_opt, generic_plant):
    res = sy.lmi_design([generic_plant], 0.0, method="brl", rtol=1e-4)
    assert gamma_opt <= res["gamma"] <= gamma_opt * 1.01
    h = _check_generic(res["K"], generic_plant, 0.0, res["gamma"])
    assert h >= gamma_opt * (1 - 1e-6)  # no state feedback beats the optimum


def test_delay_methods_tend_to_brl_from_above(gamma_opt, generic_plant):
    brl = sy.lmi_design([generic_plant], 0.0, method="brl", rtol=1e-4)["gamma"]
    for method in ("seed", "wirtinger"):
        gs = []
        for tau in (0.1, 0.01, 0.001):
            r = sy.lmi_design([generic_plant], tau, method=method, rtol=1e-4)
            _check_generic(r["K"], generic_plant, tau, r["gamma"])
            gs.append(r["gamma"])
        assert all(g >= gamma_opt * (1 - 1e-4) for g in gs), (method, gs)
        assert gs[0] >= gs[1] * (1 - 1e-3) >= gs[2] * (1 - 2e-3), (method, gs)
        assert gs[-1] <= brl * 1.02, (method, gs, brl)


def test_seed_method_2ms_reproduces_published_gain():
    d = sy.design_master(delay=0.002, method="seed")
    assert d.certificate and d.verification.passed and d.status == "optimal"
    assert d.verification.lmi_margin < 0
    # the published K (seed sec. IV) is what the corrected Theorem 2 gives near 2 ms, not at 5 ms
    assert np.allclose(d.K[1:], SEED_K[1:], rtol=0.05)
    assert 7.0 < d.gamma < 8.0


def test_seed_method_infeasible_at_5ms_names_largest_delay():
    with pytest.raises(InfeasibleDesignError, match=r"no certificate at delay 5 ms; largest certified delay") as ei:
        sy.design_master(delay=0.005, method="seed")
    assert 0.002 < ei.value.largest_delay < 0.005


def test_wirtinger_certifies_5ms_below_seed_claim():
    d = sy.design_master(delay=0.005, method="wirtinger")
    rep = d.verification
    assert d.certificate and rep.passed
    assert rep.worst_root < 0 and rep.max_hinf <= d.gamma and rep.delay_margin >= 0.005 and rep.lmi_margin < 0
    assert d.gamma < 7.6986
    # K from the variables: the peak bound (29) on |v| holds via W_bar; checked again here independently
    rep2 = sy.verify_design(d)
    assert rep2.passed


def test_direct_method_is_verified_but_not_a_certificate():
    d = sy.design_master(delay=0.005, method="direct", direct_maxiter=60)
    assert d.certificate is False and "not a Lyapunov certificate" in d.notes
    assert d.verification.passed and d.verification.worst_root < 0
    assert d.gamma < 7.6986


def test_verification_rejects_unstable_gain():
    d = sy.design_master(delay=0.002, method="seed", verify=False)
    bad = replace(d, K=-d.K)
    with pytest.raises(DesignVerificationError):
        sy.verify_design(bad)
    # the published K claimed at 5 ms: unstable there
    with pytest.raises(DesignVerificationError, match="unstable"):
        an.verify(SEED_K, CAR, ACT, UNC, delay=0.005, gamma=7.6986, grid=0)


@pytest.mark.parametrize(
    "kw,name",
    [
        (dict(zmax=0.0), "zmax"),
        (dict(zmax=-1.0), "zmax"),
        (dict(delay=-0.001), "delay"),
        (dict(delay=float("nan")), "delay"),
        (dict(umax=float("inf")), "umax"),
        (dict(eps=0.0), "eps"),
        (dict(uncertainty=Uncertainty(ms=2000.0)), "uncertainty.ms"),
        (dict(uncertainty=Uncertainty(mu=114.0)), "uncertainty.mu"),
        (dict(method="nope"), "method"),
    ],
)
def test_bad_specs_raise_value_error(kw, name):
    with pytest.raises(ValueError, match=name):
        sy.design_master(**kw)


def test_negative_deviation_rejected():
    with pytest.raises(ValueError, match="ms"):
        Uncertainty(ms=-1.0)


def test_missing_solver_is_named():
    from suspension.errors import SolverError

    with pytest.raises(SolverError, match="NOSUCHSOLVER"):
        sy.design_master(delay=0.002, solver="NOSUCHSOLVER")


def test_peak_bounds_hold_for_the_returned_variables():
    d = sy.design_master(delay=0.002, method="seed", fmax=3000.0)
    assert d.verification.passed
    V, sc = d.variables, d.scaling
    P, Kb = V["P"], V["K"]
    # energy-to-peak: max |v_s| over {x_s' P_bar^-1 x_s <= eps} is sqrt(eps Kb P_bar^-1 Kb') <= umax / su
    assert math.sqrt((Kb @ np.linalg.solve(P, Kb.T)).item()) <= 1500.0 / sc.su * (1 + 1e-6)
    # the force row S x5 / (eta fmax) is the third z2 row and obeys the same bound at every vertex
    for ms, mu in d.vertices:
        m = an.linear_model(CAR, ACT, ms, mu, fmax=3000.0)
        c = m.C2 * sc.T[None, :]
        assert c.shape[0] == 3
        for row in c:
            assert float(row @ P @ row) <= 1.0 + 1e-6


def test_to_control_names_package_or_works():
    m = an.linear_model(CAR, ACT)
    try:
        import control  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="control"):
            m.to_control()
    else:
        sys_ = m.to_control()
        assert sys_.nstates == 5


def _numpy_response(A, B, C, D, s):
    """C (sI - A)^-1 B + D at the complex frequency s, in numpy only."""
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


def test_to_control_connects_by_name():
    """The python-control system names its signals in the model's order, and control.interconnect
    connects it by those names: a road filter into road_velocity and a gain from body_acc to valve
    give the frequency response computed from the bare matrices."""
    control = pytest.importorskip("control")
    m = an.linear_model(CAR, ACT)
    plant = m.to_control()
    assert list(plant.input_labels) == ["valve", "road_velocity"]
    assert list(plant.output_labels) == ["body_acc", "deflection_ratio", "tire_load_ratio"]
    assert list(plant.state_labels) == ["x1", "x2", "x3", "x4", "x5"]
    assert list(an.linear_model(CAR, ACT, fmax=3000.0).to_control().output_labels)[-1] == "force_ratio"
    Bc, Cc = np.hstack([m.B, m.B1]), np.vstack([m.C1, m.C2])
    unnamed = control.ss(m.A, Bc, Cc, np.zeros((3, 2)))
    a, k = 30.0, 2.0e-4  # road filter pole [rad/s]; gain [m*sqrt(Pa) per m/s^2]
    road = control.ss([[-a]], [[a]], [[1.0]], [[0.0]], inputs="white", outputs="road_velocity", name="road")
    gain = control.ss([], [], [], [[-k]], inputs="body_acc", outputs="valve", name="gain")
    loop = control.interconnect(
        [plant, road, gain], inplist=["white"], outlist=["body_acc", "deflection_ratio", "tire_load_ratio"]
    )
    assert loop.ninputs == 1 and loop.noutputs == 3 and loop.nstates == 6
    # the same loop from the matrices: v = -k z1 = -k C1 x, w = the filter's state
    A = np.zeros((6, 6))
    A[:5, :5] = m.A - k * m.B @ m.C1
    A[:5, 5:] = m.B1
    A[5, 5] = -a
    B = np.zeros((6, 1))
    B[5, 0] = a
    C = np.hstack([Cc, np.zeros((3, 1))])
    for w in (0.3, 6.0, 60.0, 600.0):
        s = 1j * w
        want = _numpy_response(A, B, C, np.zeros((3, 1)), s)
        np.testing.assert_allclose(np.asarray(loop(s)).reshape(3, 1), want, rtol=1e-9, atol=1e-12)
        # the open plant, named, has the unnamed system's response column by column
        np.testing.assert_allclose(np.asarray(plant(s)), np.asarray(unnamed(s)), rtol=1e-12, atol=0)
        np.testing.assert_allclose(
            np.asarray(plant(s)), _numpy_response(m.A, Bc, Cc, np.zeros((3, 2)), s), rtol=1e-9, atol=1e-12
        )
    # road column of the open plant times the filter = the loop with k = 0
    open_loop = control.interconnect(
        [plant, road], inplist=["valve", "white"], outlist=["body_acc"], check_unused=False
    )
    s = 1j * 6.0
    np.testing.assert_allclose(
        np.asarray(open_loop(s)).reshape(1, 2)[0, 1], np.asarray(unnamed(s))[0, 1] * a / (s + a), rtol=1e-9
    )


def test_design_plot_is_bounded_by_gamma(tmp_path):
    """The plotted curves are the delayed-loop responses: their peak stays below the certified gamma."""
    import matplotlib

    matplotlib.use("Agg")
    d = sy.design_master(delay=0.002, method="seed", grid=0)
    fig = d.plot()
    ax = fig.axes[0]
    peaks = [line.get_ydata().max() for line in ax.get_lines()[:4]]
    assert len(peaks) == 4 and max(peaks) <= d.gamma
    assert max(peaks) == pytest.approx(d.verification.max_hinf, rel=0.02)
    ax.figure.savefig(tmp_path / "d.png")


def test_save_makes_its_directory_and_names_a_bad_path(tmp_path):
    """d.save("results/design.json") works in a fresh checkout, as `suspension design --out` does;
    a directory where the file should go is an OutputPathError naming the path."""
    from suspension.errors import OutputPathError

    d = sy.comfort_design()
    path = tmp_path / "results" / "sub" / "design.json"
    d.save(path)
    assert sy.load_design(path).K.tolist() == d.K.tolist()
    (tmp_path / "taken").mkdir()
    with pytest.raises(OutputPathError, match="taken"):
        d.save(tmp_path / "taken")
