"""Bad input: each is a ValueError whose message names the parameter and
the value; nothing may crash (no PanicException, no TypeError/OverflowError, no abort).

Run from the root of the checkout, with the package installed: python -m pytest tests/test_bad_inputs.py
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import suspension as s
from suspension import _core, roads

NAN, INF = float("nan"), float("inf")
SHORT = dict(t_end=0.01, dt=1e-4)  # 100 steps


def raises_named(fn, *names, value=None):
    """fn() raises ValueError whose message contains every name and repr/str of value."""
    with pytest.raises(ValueError) as ei:
        fn()
    msg = str(ei.value)
    for n in names:
        assert n in msg, f"{n!r} not in {msg!r}"
    if value is not None:
        reps = {repr(value), str(value)}
        if isinstance(value, float) and math.isfinite(value) and value == int(value):
            reps.add(str(int(value)))
        assert any(r in msg for r in reps), f"value {value!r} not in {msg!r}"
    return msg


# ----------------------------------------------------------------------------
# Physical parameters
# ----------------------------------------------------------------------------

BAD_POSITIVE = [0.0, -1.0, NAN, INF, -INF]


@pytest.mark.parametrize("field", ["ms", "mu", "ks", "kt"])
@pytest.mark.parametrize("value", BAD_POSITIVE)
def test_car_masses_and_stiffnesses(field, value):
    raises_named(lambda: s.simulate(s.QuarterCar(**{field: value}), **SHORT), field, value=value)


@pytest.mark.parametrize("field", ["cs", "ct"])
@pytest.mark.parametrize("value", [-1.0, NAN, INF])
def test_car_dampings_nonnegative_finite(field, value):
    raises_named(lambda: s.QuarterCar(**{field: value}), field, value=value)


@pytest.mark.parametrize("field", ["ps", "area", "eta", "alpha", "sigma", "tau"])
@pytest.mark.parametrize("value", BAD_POSITIVE)
def test_actuator_positive(field, value):
    raises_named(lambda: s.HydraulicActuator(**{field: value}), field, value=value)


# ----------------------------------------------------------------------------
# Run settings
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("value", BAD_POSITIVE)
def test_dt(value):
    raises_named(lambda: s.simulate(t_end=0.01, dt=value), "dt", value=value)


@pytest.mark.parametrize("value", BAD_POSITIVE)
def test_t_end(value):
    raises_named(lambda: s.simulate(t_end=value, dt=1e-4), "t_end", value=value)


def test_t_end_not_a_multiple_of_dt():
    raises_named(lambda: s.simulate(t_end=0.01005, dt=1e-4), "t_end", value=0.01005)


@pytest.mark.parametrize("value", [-1e-4, -1.0, NAN, INF])
def test_delay_negative_or_nonfinite(value):
    raises_named(lambda: s.simulate(controller=s.MasterSlave(s.SEED_K), delay=value, **SHORT), "delay", value=value)


@pytest.mark.parametrize("value", [1.5e-4, 0.00201, 3e-5])
def test_delay_not_a_multiple_of_dt(value):
    raises_named(lambda: s.simulate(controller=s.MasterSlave(s.SEED_K), delay=value, **SHORT), "delay", value=value)


@pytest.mark.parametrize("value", [0, -1, 2.0, "3"])
def test_decimate(value):
    raises_named(lambda: s.simulate(decimate=value, **SHORT), "decimate", value=value)


@pytest.mark.parametrize("field", ["zmax", "force_limit"])
@pytest.mark.parametrize("value", [0.0, -1.0, NAN])
def test_output_scales(field, value):
    raises_named(lambda: s.simulate(**{field: value}, **SHORT), field, value=value)


# ----------------------------------------------------------------------------
# Gains, arrays
# ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "K",
    [np.zeros(4), np.zeros(6), np.zeros((5, 2)), np.zeros((2, 5)), np.zeros((5, 1, 1)), []],
    ids=["4", "6", "5x2", "2x5", "5x1x1", "empty"],
)
def test_gain_wrong_shape(K):
    raises_named(lambda: s.MasterSlave(K), "K", value=None)
    with pytest.raises(ValueError) as ei:
        s.MasterSlave(K)
    assert str(np.shape(K)) in str(ei.value)


@pytest.mark.parametrize("i", [0, 4])
@pytest.mark.parametrize("bad", [NAN, INF])
def test_gain_nonfinite(i, bad):
    K = np.array(s.SEED_K, dtype=float)
    K[i] = bad
    raises_named(lambda: s.MasterSlave(K), "K", value=bad)


def test_valve_command_nan():
    u = np.zeros(101)
    u[37] = NAN
    raises_named(lambda: s.simulate(controller=s.ValveCommand(u), **SHORT), "ValveCommand.u", "37", value=NAN)
    raises_named(lambda: s.simulate(controller=s.ValveCommand(NAN), **SHORT), "ValveCommand.u", value=NAN)
    raises_named(
        lambda: s.simulate(controller=s.ValveCommand(lambda t: np.where(t > 0.00495, np.inf, 0.0)), **SHORT),
        "ValveCommand.u",
        value=INF,
    )


def test_valve_command_too_short():
    raises_named(lambda: s.simulate(controller=s.ValveCommand(np.zeros(50)), **SHORT), "ValveCommand.u", "50")


def test_profile_nan():
    h = np.zeros(101)
    h[12] = NAN
    raises_named(lambda: roads.profile(h), "profile", "12", value=NAN)


def test_profile_shorter_than_run():
    raises_named(lambda: s.simulate(road=roads.profile(np.zeros(60)), **SHORT), "profile", value=60)


def test_profile_dt_mismatch():
    raises_named(lambda: s.simulate(road=roads.profile(np.zeros(101), dt=1e-3), **SHORT), "dt")


@pytest.mark.parametrize("x0", [[0, 0, 0, NAN, 0, 0], [0, 0, 0, 0, 0, INF], [0.0] * 5, np.zeros((2, 6))])
def test_x0(x0):
    raises_named(lambda: s.simulate(x0=x0, **SHORT), "x0")


@pytest.mark.parametrize("tau_hat0", [0.005, 0.2, 0.0, -0.03, NAN])
def test_tau_hat0_outside_bounds(tau_hat0):
    raises_named(lambda: s.MasterSlave(s.SEED_K, tau_hat0=tau_hat0, tau_bounds=(0.01, 0.1)), "tau_hat0", value=tau_hat0)


@pytest.mark.parametrize("bounds", [(0.1, 0.01), (0.0, 0.1), (NAN, 0.1), (0.01, INF), 0.1, (0.01, 0.05, 0.1)])
def test_tau_bounds(bounds):
    raises_named(lambda: s.MasterSlave(s.SEED_K, tau_bounds=bounds), "tau_bounds")


@pytest.mark.parametrize("field,value", [("h1", 0.0), ("h1", NAN), ("gamma_tau", -1.0), ("gamma_tau", INF)])
def test_slave_scalars(field, value):
    raises_named(lambda: s.MasterSlave(s.SEED_K, **{field: value}), field, value=value)


@pytest.mark.parametrize(
    "make,name",
    [
        (lambda: roads.bump(height=NAN), "bump height"),
        (lambda: roads.bump(frequency=0.0), "bump frequency"),
        (lambda: roads.bump(start=-1.0), "bump start"),
        (lambda: roads.sine(frequency=-1.0), "sine frequency"),
        (lambda: roads.sine(amplitude=INF), "sine amplitude"),
    ],
)
def test_road_parameters(make, name):
    raises_named(make, name)


@pytest.mark.parametrize("kw", [dict(car="car"), dict(actuator=None), dict(road="bump"), dict(controller="passive")])
def test_wrong_object_types(kw):
    with pytest.raises(ValueError):
        s.simulate(**kw, **SHORT)


# ----------------------------------------------------------------------------
# Bugs found by this suite and fixed (kept as regression tests)
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("u", [np.zeros((101, 2)), lambda t: np.stack([t, t], 1)], ids=["array2d", "callable2d"])
def test_valve_command_2d_is_rejected(u):
    raises_named(lambda: s.simulate(controller=s.ValveCommand(u), **SHORT), "ValveCommand.u")


@pytest.mark.parametrize("u", [None, 1j, "abc", np.zeros(101) + 1j], ids=["None", "complex", "str", "complex_array"])
def test_valve_command_non_real(u):
    raises_named(lambda: s.simulate(controller=s.ValveCommand(u), **SHORT), "ValveCommand.u")


@pytest.mark.parametrize("x0", [[0, 0, 0, 0, 0, 1j], "abcdef"], ids=["complex", "str"])
def test_x0_non_real(x0):
    raises_named(lambda: s.simulate(x0=x0, **SHORT), "x0")


def test_profile_2d_is_rejected():
    raises_named(lambda: roads.profile(np.zeros((101, 3))), "profile")


def test_profile_non_numeric():
    raises_named(lambda: roads.profile(["a", "b"]), "profile")


@pytest.mark.parametrize(
    "kw",
    [dict(t_end=1e30), dict(t_end=1e-3, dt=1e-300), dict(t_end=0.01, decimate=2**70)],
    ids=["t_end_1e30", "dt_1e-300", "decimate_2^70"],
)
def test_absurd_run_length_is_value_error(kw):
    with pytest.raises(ValueError):
        s.simulate(**kw)


def test_huge_recorded_run_does_not_abort_the_interpreter():
    code = textwrap.dedent("""
        import suspension as s
        try:
            s.simulate(t_end=1e6, dt=1e-4)
        except (ValueError, MemoryError) as e:
            print("clean:", type(e).__name__, e)
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert p.returncode == 0 and "clean:" in p.stdout, (p.returncode, p.stderr[-300:])


# ----------------------------------------------------------------------------
# The binding itself
# ----------------------------------------------------------------------------


def test_panic_probe_is_runtime_error_not_panic_exception():
    with pytest.raises(BaseException) as ei:
        _core._panic_probe()
    e = ei.value
    assert type(e).__name__ != "PanicException"
    assert isinstance(e, RuntimeError)
    assert "panic" in str(e)


_CAR = dict(ms=973.0, mu=114.0, ks=42720.0, kt=101115.0, cs=1095.0, ct=14.6, g=9.81)
_ACT = dict(
    ps=10342500.0,
    area=3.35e-4,
    eta=1e-7,
    alpha=4.515e13,
    beta=1.0,
    sigma=1.545e9,
    tau=1 / 30,
    xv_max=None,
    w0_floor=1.0,
)
_SLAVE = dict(K=np.zeros(5), h1=200.0, gamma_tau=0.05, tau_hat0=1 / 30, tau_bounds=(0.01, 0.1))


def _ns(base, **over):
    """A parameter object read by attribute, as the binding reads the dataclasses, without their checks."""
    from types import SimpleNamespace

    return SimpleNamespace(**dict(base, **over))


def _core_call(**over):
    kw = dict(road=_core.RoadKind.FLAT, road_params=[], dt=1e-4, n_steps=10, delay=0.0)
    car = _ns(_CAR, **over.pop("car", {}))
    act = _ns(_ACT, **over.pop("act", {}))
    ctrl = over.pop("ctrl", _core.ControllerKind.PASSIVE)
    kw.update(over)
    return _core.simulate(car, act, ctrl, **kw)


def _batch_call(**over):
    n = 3
    cols = dict(
        ms=np.full(n, 973.0),
        mu=np.full(n, 114.0),
        tau=np.full(n, 1 / 30),
        delay=np.zeros(n),
        controller=np.full(n, int(_core.ControllerKind.PASSIVE)),
        h1=np.ones(n),
        gamma_tau=np.zeros(n),
        tau_hat0=np.ones(n),
        road=np.full(n, int(_core.RoadKind.FLAT)),
        road_params=np.zeros((n, 3)),
        road_seed=np.zeros(n, np.uint64),
        run_index=np.arange(n, dtype=np.uint64),
        dt=1e-4,
        n_steps=10,
    )
    slave = over.pop("slave", None)
    cols.update(over)
    return _core.simulate_batch(_ns(_CAR), _ns(_ACT), slave, **cols)


MS = _core.ControllerKind.MASTER_SLAVE
VC = _core.ControllerKind.VALVE_COMMAND


@pytest.mark.parametrize(
    "over,name",
    [
        (dict(n_steps=0), "n_steps"),
        (dict(decimate=0), "decimate"),
        (dict(dt=NAN), "dt"),
        (dict(road=_core.RoadKind.BUMP, road_params=[0.06]), "road_params"),
        (dict(road=_core.RoadKind.ISO8608, road_params=[9.0, 20.0, 0.01]), "road class"),
        (dict(road=_core.RoadKind.PROFILE), "profile"),
        (dict(road=_core.RoadKind.PROFILE, profile=np.zeros(5)), "profile length"),
        (dict(ctrl=VC), "valve"),
        (dict(ctrl=VC, valve=np.zeros(3)), "valve command length"),
        (dict(ctrl=MS), "slave"),
        (dict(ctrl=MS, slave=_ns(_SLAVE, K=np.zeros(4))), "K"),
        (dict(ctrl=MS, slave=_ns(_SLAVE, tau_hat0=0.5)), "tau_hat0"),
        (dict(car=dict(ms=0.0)), "ms"),
        (dict(act=dict(ps=-1.0)), "ps"),
        (dict(x0=[0, 0, NAN, 0, 0, 0]), "x0[2]"),
    ],
)
def test_core_validates_without_the_python_layer(over, name):
    """The compiled core validates on its own (a second line of defence): ValueError naming the input."""
    raises_named(lambda: _core_call(**over), name)


@pytest.mark.parametrize(
    "over,name",
    [
        (dict(controller=np.full(3, 7)), "controller kind"),
        (dict(controller=np.full(3, int(VC))), "controller kind"),
        (dict(controller=np.full(3, int(MS))), "slave"),
        (dict(road=np.full(3, 9)), "road kind"),
        (dict(ms=np.array([973.0, -1.0, 973.0])), "row 1: ms"),
        (
            dict(road=np.array([0, 4, 0]), road_params=np.array([[0, 0, 0], [9.0, 20.0, 0.01], [0, 0, 0]])),
            "row 1: road class",
        ),
    ],
)
def test_core_batch_validates_without_the_python_layer(over, name):
    raises_named(lambda: _batch_call(**over), name)


# ----------------------------------------------------------------------------
# Random garbage: only ValueError, never a crash
# ----------------------------------------------------------------------------

garbage_float = st.one_of(
    st.sampled_from([NAN, INF, -INF, 0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 5e-324]),
    st.floats(allow_nan=True, allow_infinity=True),
)


def g(good, p_bad=8):
    """Mostly good values, garbage about 1 time in p_bad, so that runs do get through."""
    return st.one_of(*([good] * (p_bad - 1)), garbage_float)


@st.composite
def runs(draw):
    dt = draw(g(st.sampled_from([1e-4, 5e-4, 1e-3, 2.5e-3])))
    nsteps = draw(st.integers(1, 300))
    good_dt = isinstance(dt, float) and math.isfinite(dt) and dt > 0
    t_end = draw(g(st.just(nsteps * dt if good_dt else 0.1)))
    car_kw = draw(
        st.dictionaries(
            st.sampled_from(["ms", "mu", "ks", "kt", "cs", "ct", "g"]), g(st.floats(1e-3, 1e6), 12), max_size=3
        )
    )
    act_kw = draw(
        st.dictionaries(
            st.sampled_from(["ps", "area", "eta", "alpha", "beta", "sigma", "tau", "xv_max", "w0_floor"]),
            g(st.floats(1e-9, 1e14), 12),
            max_size=3,
        )
    )
    kind = draw(st.sampled_from(["passive", "valve", "valve_fn", "ms", "ms"]))
    n = nsteps
    if kind == "passive":
        ctrl = lambda: s.Passive()
    elif kind == "valve":
        u = draw(
            st.one_of(
                g(st.floats(-1e-3, 1e-3)),
                st.lists(g(st.floats(-1e-3, 1e-3), 50), min_size=0, max_size=n + 2).map(np.array),
            )
        )
        ctrl = lambda: s.ValveCommand(u)
    elif kind == "valve_fn":
        amp = draw(g(st.floats(-1e-3, 1e-3)))
        ctrl = lambda: s.ValveCommand(lambda t: amp * np.sin(40 * t))
    else:
        K = draw(
            st.one_of(
                st.lists(g(st.floats(-100, 100), 20), min_size=4, max_size=6),
                st.sampled_from(
                    [np.zeros((5, 2)), np.zeros((1, 5)), np.zeros((5, 1)), s.SEED_K, 100 * s.SEED_K, -s.SEED_K]
                ),
            )
        )
        h1 = draw(g(st.floats(1e-3, 1e4)))
        gam = draw(g(st.floats(0, 1e9)))
        lo = draw(g(st.floats(1e-3, 0.05)))
        hi = draw(g(st.floats(0.05, 1.0)))
        th0 = draw(g(st.floats(1e-3, 1.0) if draw(st.booleans()) else st.just(0.05)))
        ctrl = lambda: s.MasterSlave(K, h1=h1, gamma_tau=gam, tau_hat0=th0, tau_bounds=(lo, hi))
    road_kind = draw(st.sampled_from(["flat", "bump", "sine", "profile"]))
    rp = draw(st.lists(g(st.floats(0.0, 10.0)), min_size=3, max_size=3))
    if road_kind == "flat":
        road = lambda: roads.flat()
    elif road_kind == "bump":
        road = lambda: roads.bump(rp[0] / 100, rp[1], start=rp[2] / 100)
    elif road_kind == "sine":
        road = lambda: roads.sine(rp[0] / 100, *rp[1:])
    else:
        m = draw(st.one_of(st.just(n + 1), st.integers(0, n + 3)))
        heights = draw(st.lists(g(st.floats(-0.1, 0.1), 100), min_size=m, max_size=m))
        road = lambda: roads.profile(np.array(heights, dtype=float), dt=dt)
    delay = draw(g(st.integers(0, 60).map(lambda k: k * (dt if good_dt else 1e-4))))
    decimate = draw(
        st.one_of(st.integers(1, 50), st.integers(1, 50), st.integers(-2, 500), st.sampled_from([1.5, None]))
    )
    x0 = draw(st.one_of(st.none(), st.none(), st.lists(g(st.floats(-1e-2, 1e-2), 10), min_size=5, max_size=7)))
    return dict(
        car_kw=car_kw, act_kw=act_kw, ctrl=ctrl, road=road, dt=dt, t_end=t_end, delay=delay, decimate=decimate, x0=x0
    )


def _bounded(spec) -> bool:
    """Keep the fuzzing away from the known huge-run bugs (tested above):
    only runs of at most ~1e5 steps are attempted."""
    dt, t_end = spec["dt"], spec["t_end"]
    try:
        if math.isfinite(dt) and dt > 0 and math.isfinite(t_end) and t_end > 0:
            return t_end / dt < 1e5
    except TypeError:
        pass
    return True


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(runs())
def test_random_garbage_only_value_error(spec):
    if not _bounded(spec):
        return
    try:
        car = s.QuarterCar(**spec["car_kw"])
        act = s.HydraulicActuator(**spec["act_kw"])
        ctrl = spec["ctrl"]()
        road = spec["road"]()
        r = s.simulate(
            car,
            act,
            ctrl,
            road,
            t_end=spec["t_end"],
            dt=spec["dt"],
            delay=spec["delay"],
            decimate=spec["decimate"],
            x0=spec["x0"],
        )
    except ValueError as e:
        assert type(e).__name__ != "PanicException"
        assert str(e)  # a message
        event("ValueError")
        return
    event("ran (diverged)" if r.diverged else "ran")
    # A run that returns is well formed: finite recorded states, or diverged with a time.
    assert r.states.shape[1] == 6
    assert r.diverged or np.all(np.isfinite(r.states))
    if r.diverged:
        assert math.isfinite(r.diverged_at) and r.diverged_at > 0


pos = st.floats(min_value=5e-324, max_value=1e300, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    car=st.fixed_dictionaries({k: pos for k in ("ms", "mu", "ks", "kt", "g")}),
    act=st.fixed_dictionaries({k: pos for k in ("ps", "area", "eta", "alpha", "sigma", "tau", "w0_floor")}),
    K=st.lists(st.floats(-1e300, 1e300, allow_nan=False), min_size=5, max_size=5),
    x0=st.lists(st.floats(-1e300, 1e300, allow_nan=False), min_size=6, max_size=6),
    h1=pos,
    gamma=st.floats(0, 1e300),
    height=st.floats(-1e300, 1e300, allow_nan=False),
    delay_steps=st.integers(0, 50),
    n=st.integers(1, 200),
)
def test_extreme_valid_values_never_crash(car, act, K, x0, h1, gamma, height, delay_steps, n):
    """Every value inside its domain but extreme (1e-323 .. 1e300): the run returns
    (finite, or diverged with a time) or raises ValueError; never a panic or a crash."""
    dt = 1e-4
    try:
        r = s.simulate(
            s.QuarterCar(**car),
            s.HydraulicActuator(**act),
            s.MasterSlave(K, h1=h1, gamma_tau=gamma),
            roads.bump(height),
            t_end=n * dt,
            dt=dt,
            delay=delay_steps * dt,
            x0=x0,
        )
    except ValueError:
        event("ValueError")
        return
    event("diverged" if r.diverged else "ran")
    assert r.diverged or np.all(np.isfinite(r.states))
    if r.diverged:
        assert 0 < r.diverged_at <= n * dt + 1e-12


def test_delay_of_absurd_length_is_value_error():
    # Found by hypothesis: delay / dt overflowed to inf and round() raised OverflowError.
    raises_named(lambda: s.simulate(road=roads.flat(), dt=1e-300, t_end=1e-300, delay=1e300), "delay")
