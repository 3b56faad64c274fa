"""The options of the reproduction, with the seed's values, and their checks.

Light on purpose (no numpy): the command line reads :data:`DEFAULTS`,
:data:`OPTION_HELP` and :data:`METAVARS` to build its parser.
"""

from __future__ import annotations

from typing import Any

from .. import defaults
from ..params import QuarterCar
from ..validation import check_finite, check_nonnegative, check_positive, parse_class

__all__ = ["SEED_CLAIMS", "DEFAULTS", "OPTION_HELP", "METAVARS", "check_config"]


#: The seed's numbers (section IV) that the report sets beside ours.
SEED_CLAIMS: dict[str, Any] = {
    "gamma_min": 7.6986,
    "K": list(defaults.SEED_K),
    "max_deflection": 0.028,
    "zmax": 0.08,
    "max_tire_ratio": 0.205,
    "valve_limit": 0.01,
    "tau_hat_final": 0.0333,
}

#: Options of reproduce() with the seed's values; the CLI and --config use the same keys.
DEFAULTS: dict[str, Any] = {
    "delay": defaults.DELAY,
    "ms_uncertainty": defaults.MS_UNCERTAINTY,
    "mu_uncertainty": defaults.MU_UNCERTAINTY,
    "zmax": defaults.ZMAX,
    "umax": defaults.UMAX,
    "eps": defaults.EPS,
    "methods": ["wirtinger"],
    "seed_check_delay": 0.002,
    "bump_height": defaults.BUMP_HEIGHT,
    "bump_frequency": defaults.BUMP_FREQUENCY,
    "speed_kmh": defaults.BUMP_SPEED_KMH,
    "t_end": defaults.T_END,
    "dt": defaults.DT,
    "decimate": 10,
    "h1": defaults.SLAVE_H1,
    "gamma_tau": defaults.SLAVE_GAMMA_TAU,
    "true_valve_tau": 0.05,
    "delay_sweep_max": 0.008,
    "delay_sweep_points": 17,
    "gamma_curve_points": 8,
    "freq_points": 400,
    "verify_grid": 3,
    "comfort": True,
    "ride_runs": 100,
    "ride_t_end": 10.0,
    "ride_class": "C",
    "ride_speed": 20.0,
    "rough_class": "D",
    "rough_speed": 10.0,
    "figures": True,
}

#: One line per option, with its unit (used by ``--help`` and docs/reproduce.md).
OPTION_HELP: dict[str, str] = {
    "delay": "input delay tau of the master [s] (seed: 0.005)",
    "ms_uncertainty": "half-width of the sprung-mass box |d ms| [kg] (seed: 195)",
    "mu_uncertainty": "half-width of the unsprung-mass box |d mu| [kg] (seed: 25)",
    "zmax": "suspension deflection bound [m] (seed: 0.08)",
    "umax": "bound on the master output |K x| [m*sqrt(Pa)] (seed: 1500, printed as N; docs/model.md erratum 13)",
    "eps": "disturbance-energy level epsilon of Theorem 2 [-] (seed: 1)",
    "methods": "less conservative synthesis methods tried at the spec delay, comma separated, from "
    "wirtinger, direct, brl; empty for none (default: wirtinger)",
    "seed_check_delay": "extra delay at which the seed's method is also run, to compare its gamma and K with the "
    "published ones [s] (default 0.002; 0 = off)",
    "bump_height": "bump height h [m] (seed: 0.06)",
    "bump_frequency": "bump frequency f [Hz] (seed: 8)",
    "speed_kmh": "vehicle speed [km/h]; sets the bump length v/f (seed: 45)",
    "t_end": "length of each bump run [s] (default 3)",
    "dt": "integration step [s] (default 1e-4); delays are rounded down to a multiple of it",
    "decimate": "keep every n-th sample of the trajectories [-] (default 10)",
    "h1": "slave error decay rate h1 [1/s] (default 200, docs/model.md sec. 6.3)",
    "gamma_tau": "adaptation gain gamma_tau of the slave [s/(m^2 Pa)] (default 0.05, docs/model.md sec. 6.3)",
    "true_valve_tau": "true valve time constant of the adaptation run [s] (default 0.05; nominal 1/30)",
    "delay_sweep_max": "largest delay of the gamma / rightmost-root sweep [s] (default 0.008)",
    "delay_sweep_points": "number of delays in that sweep [-] (default 17)",
    "gamma_curve_points": "delays (evenly spaced in (0, delay_sweep_max]) at which the seed's method and the "
    "wirtinger method are re-solved for the certified gamma-against-delay curve [-] "
    "(default 8; 0 = off)",
    "freq_points": "frequencies in the frequency-response figure [-] (default 400)",
    "verify_grid": "mass-grid size n (n x n) of each design's verification [-] (default 3)",
    "comfort": "the ride section: the shipped comfort design and its trade-off family against the passive car on "
    "ISO 8608 roads, each run again in the nonlinear Monte Carlo (true/false; default true; at the seed's spec only)",
    "ride_runs": "runs per controller and road of the ride section, uniform over the mass box [-] (default 100)",
    "ride_t_end": "length of each ride run [s] (default 10)",
    "ride_class": "ISO 8608 class of the road the comfort design was tuned on (default C)",
    "ride_speed": "speed on that road [m/s] (default 20)",
    "rough_class": "ISO 8608 class of a rougher road it was not tuned on (default D)",
    "rough_speed": "speed on the rougher road [m/s] (default 10)",
    "figures": "write the PNG figures (true/false; default true)",
}

_METHODS_OK = ("wirtinger", "direct", "brl", "seed")

#: The metavariable (unit) of each option on the command line.
METAVARS: dict[str, str] = {
    "delay": "S",
    "ms_uncertainty": "KG",
    "mu_uncertainty": "KG",
    "zmax": "M",
    "umax": "M_SQRT_PA",
    "eps": "EPS",
    "methods": "LIST",
    "seed_check_delay": "S",
    "bump_height": "M",
    "bump_frequency": "HZ",
    "speed_kmh": "KMH",
    "t_end": "S",
    "dt": "S",
    "decimate": "N",
    "h1": "PER_S",
    "gamma_tau": "GAIN",
    "true_valve_tau": "S",
    "delay_sweep_max": "S",
    "delay_sweep_points": "N",
    "freq_points": "N",
    "verify_grid": "N",
    "gamma_curve_points": "N",
    "ride_runs": "N",
    "ride_t_end": "S",
    "ride_class": "CLASS",
    "ride_speed": "M_PER_S",
    "rough_class": "CLASS",
    "rough_speed": "M_PER_S",
}


# ---------------------------------------------------------------- configuration
def _as_bool(name: str, v: Any) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in ("true", "yes", "1", "on", "false", "no", "0", "off"):
        return v.strip().lower() in ("true", "yes", "1", "on")
    raise ValueError(f"{name} must be true or false, got {v!r}")


def _as_float(name: str, v: Any, *, positive: bool = True, nonneg: bool = False) -> float:
    if nonneg:
        return check_nonnegative(name, v)
    return check_positive(name, v) if positive else check_finite(name, v)


def _as_int(name: str, v: Any, lo: int) -> int:
    if isinstance(v, bool):
        raise ValueError(f"{name} must be an integer, got {v!r}")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {v!r}") from None
    if not f.is_integer() or f < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    return int(f)


def _as_methods(v: Any) -> list[str]:
    if isinstance(v, str):
        items = [s.strip() for s in v.split(",") if s.strip()]
    elif isinstance(v, (list, tuple)):
        items = [str(s).strip() for s in v]
    else:
        raise ValueError(f"methods must be a list of method names, got {v!r}")
    for m in items:
        if m not in _METHODS_OK:
            raise ValueError(f"methods: unknown method {m!r} (choose from wirtinger, direct, brl)")
    return [m for m in items if m != "seed"]


def check_config(overrides: dict | None = None) -> dict:
    """DEFAULTS updated with ``overrides``, validated.

    Parameters
    ----------
    overrides : dict, optional
        Options to change, keys of :data:`DEFAULTS`, in the units of :data:`OPTION_HELP`
        (strings such as "0.5", "true" or "wirtinger,direct" are accepted, as from a config file).

    Returns
    -------
    dict
        Every option, converted to its type (float, int, bool, list of method names).

    Raises
    ------
    ValueError
        Naming the bad key: an unknown option, a value of the wrong type or sign, a dt
        longer than t_end, a delay not shorter than t_end, or a mass box that reaches zero mass.
    """
    cfg = dict(DEFAULTS)
    for k, v in (overrides or {}).items():
        if k not in DEFAULTS:
            raise ValueError(f"unknown option {k!r} (known: {', '.join(DEFAULTS)})")
        cfg[k] = v
    for k in ("ms_uncertainty", "mu_uncertainty"):
        cfg[k] = _as_float(k, cfg[k], nonneg=True)
    cfg["delay"] = _as_float("delay", cfg["delay"], nonneg=True)
    cfg["true_valve_tau"] = _as_float("true_valve_tau", cfg["true_valve_tau"])
    cfg["seed_check_delay"] = _as_float("seed_check_delay", cfg["seed_check_delay"], nonneg=True)
    for k in (
        "zmax",
        "umax",
        "eps",
        "bump_height",
        "bump_frequency",
        "speed_kmh",
        "t_end",
        "dt",
        "h1",
        "delay_sweep_max",
    ):
        cfg[k] = _as_float(k, cfg[k])
    cfg["gamma_tau"] = _as_float("gamma_tau", cfg["gamma_tau"], nonneg=True)
    cfg["decimate"] = _as_int("decimate", cfg["decimate"], 1)
    cfg["delay_sweep_points"] = _as_int("delay_sweep_points", cfg["delay_sweep_points"], 2)
    cfg["freq_points"] = _as_int("freq_points", cfg["freq_points"], 10)
    cfg["gamma_curve_points"] = _as_int("gamma_curve_points", cfg["gamma_curve_points"], 0)
    cfg["verify_grid"] = _as_int("verify_grid", cfg["verify_grid"], 0)
    cfg["methods"] = _as_methods(cfg["methods"])
    cfg["figures"] = _as_bool("figures", cfg["figures"])
    cfg["comfort"] = _as_bool("comfort", cfg["comfort"])
    cfg["ride_runs"] = _as_int("ride_runs", cfg["ride_runs"], 1)
    for k in ("ride_t_end", "ride_speed", "rough_speed"):
        cfg[k] = _as_float(k, cfg[k])
    for k in ("ride_class", "rough_class"):
        cfg[k] = parse_class(cfg[k], k)
    if cfg["dt"] > cfg["t_end"]:
        raise ValueError(f"dt={cfg['dt']!r} must not exceed t_end={cfg['t_end']!r}")
    if cfg["delay"] >= cfg["t_end"]:
        raise ValueError(f"delay={cfg['delay']!r} must be shorter than t_end={cfg['t_end']!r}")
    car = QuarterCar()
    if cfg["ms_uncertainty"] >= car.ms or cfg["mu_uncertainty"] >= car.mu:
        raise ValueError(f"the mass box must stay inside the masses (ms < {car.ms}, mu < {car.mu} kg)")
    return cfg
