"""The seed's numbers and the package's defaults, once (docs/model.md, Table 1).

Every other module takes its defaults from here. Plain Python numbers, no
imports: this module is at the bottom of the package.
"""

from __future__ import annotations

#: The seed's published master gain (section IV), on x1..x5, in m*sqrt(Pa) per
#: state unit (v = K x, seed eq. 30). Unstable under the seed's own 5 ms delay
#: (docs/model.md erratum 11).
SEED_K: tuple[float, float, float, float, float] = (19.2347, 66.7809, 2.2915, -4.8484, -2.3538)

#: Standard gravity [m/s^2], used in the tire-load ratio kt*x2/((ms+mu) g) (seed eq. 8).
GRAVITY = 9.81

#: One km/h in m/s.
KMH = 1.0 / 3.6

#: Nominal valve time constant tau-bar [s] (seed Fig. 8: "set value 0.0333 s").
VALVE_TAU = 1.0 / 30.0

# ---------------------------------------------------------------- slave law (docs/model.md sec. 6.3)
#: Slave error decay rate h1 [1/s].
SLAVE_H1 = 200.0
#: Adaptation gain gamma_tau of tau_hat [s/(m^2 Pa)]: d tau_hat/dt = -gamma_tau e nu (M14), with the tracking
#: error e in m*sqrt(Pa) and nu in m*sqrt(Pa)/s, so gamma_tau e nu is dimensionless.
SLAVE_GAMMA_TAU = 0.05
#: Initial estimate tau_hat(0) of the valve time constant [s].
SLAVE_TAU_HAT0 = VALVE_TAU
#: Projection bounds of tau_hat [s]: a factor of about 3 around the nominal 1/30 s.
SLAVE_TAU_BOUNDS = (0.01, 0.1)

# ---------------------------------------------------------------- the seed's synthesis spec (section IV)
#: Input delay tau of the master [s].
DELAY = 0.005
#: Half-widths of the mass box |d ms|, |d mu| [kg].
MS_UNCERTAINTY = 195.0
MU_UNCERTAINTY = 25.0
#: Suspension deflection bound zmax [m].
ZMAX = 0.08
#: Bound on the master output |K x| [m*sqrt(Pa)] (printed as 1500 N; docs/model.md erratum 13).
UMAX = 1500.0
#: Disturbance-energy level epsilon of Theorem 2 [-].
EPS = 1.0

# ---------------------------------------------------------------- runs
#: The seed's isolated bump: height [m], frequency [Hz], speed [km/h].
BUMP_HEIGHT = 0.06
BUMP_FREQUENCY = 8.0
BUMP_SPEED_KMH = 45.0
#: The same speed [m/s] (45 km/h = 12.5 m/s exactly) and the bump's length [m]: L = v / f = 1.5625 m.
BUMP_SPEED = 12.5
BUMP_LENGTH = BUMP_SPEED / BUMP_FREQUENCY
#: Integration step [s] and run length [s] of a bump run.
DT = 1e-4
T_END = 3.0
#: Force scale [N] of the reported force ratio.
FORCE_LIMIT = 1500.0
#: Valve travel [m] the Monte-Carlo summary checks (seed Fig. 7: +-0.01 m).
VALVE_LIMIT = 0.01
#: ISO 8608 low spatial cut-off of the road generator [cycles/m].
ISO8608_CUTOFF = 0.01

# ---------------------------------------------------------------- sensors (docs/model.md Table 2)
#: Default white-noise RMS of each measured signal [SI unit of the signal]: deflection 0.1 mm,
#: accelerometers 0.02 m/s^2, load pressure 0.05 % of the seed's Ps = 10 342 500 Pa, spool 1 um.
SENSOR_NOISE = {
    "deflection": 1e-4,
    "body_acc": 0.02,
    "wheel_acc": 0.02,
    "pressure": 0.0005 * 10_342_500.0,
    "spool": 1e-6,
}
#: Default controller (sampling) rate [Hz].
SENSOR_RATE = 1000.0
#: Slowest decay rate [1/s] the sampled-loop check (``analysis.verify_sampled``) accepts: a loop
#: whose slowest mode decays slower than this (a time constant beyond 2 s) is stable on paper
#: only, as the 0.0035 1/s mode of the plain filter was (docs/sensors.md sec. 9).
LOOP_MIN_DECAY = 0.5
#: A verified design is flagged *marginal* (it passes, but by little) when its rightmost root is
#: slower than this decay [1/s] (a time constant above 2 s) ...
MARGINAL_DECAY = 0.5
#: ... or when its LMI certificate holds by less than this (worst block eigenvalue above
#: -MARGINAL_LMI in the synthesis's scaled coordinates [-]). A gamma-optimal design sits near the
#: boundary by construction: the shipped 5 ms Wirtinger and comfort designs hold by 3.0e-5; the
#: seed's design at 2.6 ms by 1.3e-6, which is the solver's tolerance, not a margin.
MARGINAL_LMI = 1e-5
#: Largest filter decay margin [1/s] the box filter searches (``analysis.box_filter``): beyond
#: about 1.3 1/s at 1 kHz the light vertices slow down again, and at 2 kHz beyond 0.7 1/s.
FILTER_MAX_DECAY = 3.0
#: Road-weight factors (q / r) the box filter tries in turn, and the loop decay rate [1/s] that
#: stops the search (``analysis.box_filter``). The first, ten times the road's level, makes the
#: filter trust its sensors more than its model: a filter modelled at the light vertex locks the
#: valve on the w0 floor after the bump at the heavy one with the road's own weight (3.3x the
#: passive car's peak), not with ten times it (0.78x; docs/sensors.md sec. 9).
FILTER_Q_RATIOS = (10.0, 30.0, 100.0, 3.0, 1.0)
FILTER_TARGET_DECAY = 0.75
