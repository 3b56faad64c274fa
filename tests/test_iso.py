"""ISO 8608 road profiles and the ISO 2631-1 Wk filter, through the compiled core.

Methods and constants: docs/roads_and_comfort.md (docs/model.md, "Roads" and
"Comfort metric"). Uses the binding functions

    suspension._core.iso8608_profile(road_class, speed, dt, n, seed, run_index=0, cutoff=0.01)
    suspension._core.wk_filter(acc, dt)

and skips, with the reason, while the installed `suspension._core` lacks them.
"""

import math

import numpy as np
import pytest

try:
    from suspension import _core
except ImportError as exc:  # package not built/installed yet
    _core = None
    _SKIP_REASON = f"suspension._core is not importable ({exc})"
else:
    _missing = [f for f in ("iso8608_profile", "wk_filter") if not hasattr(_core, f)]
    _SKIP_REASON = f"suspension._core lacks {', '.join(_missing)}" if _missing else ""

pytestmark = pytest.mark.skipif(bool(_SKIP_REASON), reason=_SKIP_REASON or "n/a")

N0 = 0.1  # ISO 8608 reference spatial frequency [cycles/m]
GD_N0 = {c: 16e-6 * 4.0**k for k, c in enumerate("ABCDEFGH")}  # [m^3]


def gd_iso(road_class, n):
    """ISO 8608 class PSD Gd(n) = Gd(n0) (n/n0)^-2, waviness 2 (no cut-off)."""
    return GD_N0[road_class] * (n / N0) ** -2.0


# --------------------------------------------------------------------------- roads

# 2^21 samples at dt = 1 ms (35 min of driving); Welch segments of 2^15 samples
# (df = 0.031 Hz, 127 half-overlapping Hann segments).
PSD_DT = 1e-3
PSD_N = 2**21
PSD_NPERSEG = 2**15
BAND = (0.05, 2.0)  # spatial band checked [cycles/m]
N_BANDS = 10  # log-spaced sub-bands (about 1/2 octave each)
# Tolerances. Expected deviations: statistical scatter of a sub-band estimate
# (>= 7 bins x 127 segments) is <= 5 %; the generator's low cut-off n_c = 0.01
# cycles/m lowers the PSD by the factor 1/(1 + (n_c/n)^2), i.e. -4 % at
# 0.05 cycles/m and < 1 % above 0.1 cycles/m; Hann-window leakage on the n^-2
# slope and aliasing at dt = 1 ms are below 1 %.
TOL_MEAN_LOG = math.log(1.10)  # mean log-ratio over the band: within 10 %
TOL_BAND_LOG = math.log(1.30)  # each sub-band: within 30 %


def spatial_welch(z, speed, dt):
    """Welch PSD of a time-sampled profile converted to spatial frequency:
    n = f / v, G(n) = v G(f)."""
    from scipy.signal import welch

    f, g_f = welch(z, fs=1.0 / dt, window="hann", nperseg=PSD_NPERSEG, detrend="constant")
    return f / speed, g_f * speed


@pytest.mark.parametrize(
    "road_class,speed,run_index",
    [("C", 10.0, 0), ("C", 25.0, 1), ("E", 10.0, 2), ("E", 25.0, 3)],
)
def test_iso8608_psd_matches_class(road_class, speed, run_index):
    z = np.asarray(_core.iso8608_profile(road_class, speed, PSD_DT, PSD_N, 20260, run_index=run_index))
    assert z.shape == (PSD_N,)
    assert z.dtype == np.float64
    assert np.all(np.isfinite(z))
    n, g = spatial_welch(z, speed, PSD_DT)
    edges = np.geomspace(BAND[0], BAND[1], N_BANDS + 1)
    log_ratios = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (n >= lo) & (n < hi)
        assert sel.sum() >= 5, "too few Welch bins in a sub-band"
        # mean PSD over the sub-band vs the mean of Gd over the same bins
        log_ratios.append(math.log(g[sel].mean() / gd_iso(road_class, n[sel]).mean()))
    log_ratios = np.array(log_ratios)
    worst = np.max(np.abs(log_ratios))
    mean = log_ratios.mean()
    assert abs(mean) < TOL_MEAN_LOG, (
        f"class {road_class} at {speed} m/s: mean log PSD ratio {mean:+.3f} (per band {np.round(log_ratios, 3)})"
    )
    assert worst < TOL_BAND_LOG, (
        f"class {road_class} at {speed} m/s: worst band log ratio {worst:.3f} (per band {np.round(log_ratios, 3)})"
    )


def test_iso8608_class_scaling():
    # same seed and run: class E has 16x the Gd of class C, i.e. exactly 4x the height
    zc = np.asarray(_core.iso8608_profile("C", 20.0, 1e-3, 1000, 5, run_index=0))
    ze = np.asarray(_core.iso8608_profile("E", 20.0, 1e-3, 1000, 5, run_index=0))
    np.testing.assert_allclose(ze, 4.0 * zc, rtol=1e-12)
    # stationary variance pi Gd(n0) n0^2 / (2 n_c), over many short runs' first samples
    z0 = np.array([_core.iso8608_profile("C", 20.0, 1e-3, 1, 9, run_index=i)[0] for i in range(4000)])
    var = np.pi * GD_N0["C"] * N0**2 / (2 * 0.01)
    assert abs(z0.var() / var - 1.0) < 5 * math.sqrt(2 / 4000)


def test_iso8608_determinism_and_runs():
    a = np.asarray(_core.iso8608_profile("C", 20.0, 1e-3, 5000, 42, run_index=3))
    b = np.asarray(_core.iso8608_profile("C", 20.0, 1e-3, 5000, 42, run_index=3))
    assert a.tobytes() == b.tobytes()
    c = np.asarray(_core.iso8608_profile("C", 20.0, 1e-3, 5000, 42, run_index=4))
    d = np.asarray(_core.iso8608_profile("C", 20.0, 1e-3, 5000, 43, run_index=3))
    assert not np.any(a == c)
    assert not np.any(a == d)
    # run_index defaults to 0 and cutoff to 0.01
    e = np.asarray(_core.iso8608_profile("C", 20.0, 1e-3, 10, 42))
    f = np.asarray(_core.iso8608_profile("C", 20.0, 1e-3, 10, 42, run_index=0, cutoff=0.01))
    assert e.tobytes() == f.tobytes()
    # pinned: Iso8608::generate_run(dt, n, seed, run_index), i.e. the generator
    # Xoshiro256PlusPlus::seed_from_u64(run_seed(42, 3)) of rust/iso8608.rs
    np.testing.assert_array_equal(a[:3], [-0.005642307117992185, -0.004308322426741001, -0.00295650581779137])


@pytest.mark.parametrize("bad", ["Z", "", "AB", "c1"])
def test_iso8608_unknown_class_is_value_error(bad):
    with pytest.raises(ValueError, match="road class"):
        _core.iso8608_profile(bad, 20.0, 1e-3, 10, 0)


@pytest.mark.parametrize(
    "kwargs",
    [dict(speed=0.0), dict(speed=-5.0), dict(speed=float("nan")), dict(dt=0.0), dict(cutoff=0.0)],
)
def test_iso8608_bad_numbers_are_value_errors(kwargs):
    args = dict(road_class="C", speed=20.0, dt=1e-3, n=10, seed=0, cutoff=0.01)
    args.update(kwargs)
    with pytest.raises(ValueError):
        _core.iso8608_profile(
            args["road_class"], args["speed"], args["dt"], args["n"], args["seed"], cutoff=args["cutoff"]
        )


# --------------------------------------------------------------------------- Wk

# ISO 2631-1:1997 Table 3, Wk weighting factors x 1000 at one-third-octave
# band centres (principal range 0.5-80 Hz).
WK_TABLE3 = {
    0.5: 418,
    0.63: 459,
    0.8: 477,
    1.0: 482,
    1.25: 484,
    1.6: 494,
    2.0: 531,
    2.5: 631,
    3.15: 804,
    4.0: 967,
    5.0: 1039,
    6.3: 1054,
    8.0: 1036,
    10.0: 988,
    12.5: 902,
    16.0: 768,
    20.0: 636,
    25.0: 513,
    31.5: 405,
    40.0: 314,
    50.0: 246,
    63.0: 186,
    80.0: 132,
}
WK_DT = 1e-4
WK_SETTLE = 10.0  # [s]; slowest pole 0.4 Hz Butterworth, time constant 0.56 s
WK_TOL = 0.02  # table rounding (3 digits) + digital-vs-analog error (< 0.02 % at dt = 1e-4)


def sine_gain(f, dt=WK_DT):
    """Steady-state gain of wk_filter for a unit sine at f, by a least-squares
    fit of c sin + d cos after the settling time."""
    n_meas = int(round(max(2.0, math.ceil(4 * f)) / f / dt))
    n_settle = int(WK_SETTLE / dt)
    t = np.arange(n_settle + n_meas) * dt
    x = np.sin(2 * np.pi * f * t)
    y = np.asarray(_core.wk_filter(x, dt))
    assert y.shape == x.shape
    tm = t[n_settle:]
    basis = np.column_stack([np.sin(2 * np.pi * f * tm), np.cos(2 * np.pi * f * tm)])
    coef, *_ = np.linalg.lstsq(basis, y[n_settle:], rcond=None)
    return float(np.hypot(*coef))


@pytest.mark.parametrize("f", [0.5, 1.0, 2.0, 4.0, 6.3, 8.0, 12.5, 20.0, 31.5, 50.0, 80.0])
def test_wk_filter_sine_gain_matches_iso_table(f):
    gain = sine_gain(f)
    expect = WK_TABLE3[f] / 1000.0
    assert abs(gain / expect - 1.0) < WK_TOL, f"{f} Hz: gain {gain:.4f} vs ISO 2631-1 table {expect:.3f}"


def test_wk_filter_linear_causal_and_rejects_dc():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(20000)
    y1 = np.asarray(_core.wk_filter(x, 1e-3))
    y2 = np.asarray(_core.wk_filter(3.0 * x, 1e-3))
    np.testing.assert_allclose(y2, 3.0 * y1, rtol=1e-10, atol=1e-12)
    # causal: changing the future does not change the past
    x3 = x.copy()
    x3[10000:] = 0.0
    y3 = np.asarray(_core.wk_filter(x3, 1e-3))
    np.testing.assert_array_equal(y3[:10000], y1[:10000])
    # DC is removed by the 0.4 Hz band limit
    y_dc = np.asarray(_core.wk_filter(np.ones(100000), 1e-3))
    assert abs(y_dc[-1]) < 1e-6


@pytest.mark.parametrize("dt", [0.0, -1e-3, 0.005, 0.01, float("nan")])
def test_wk_filter_bad_dt_is_value_error(dt):
    with pytest.raises(ValueError, match="dt"):
        _core.wk_filter(np.zeros(10), dt)
