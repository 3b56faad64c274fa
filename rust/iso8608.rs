//! ISO 8608 random road profiles, classes A–H, generated in the time domain
//! (docs/model.md, section "Roads"; full derivation in docs/roads_and_comfort.md).
//!
//! # Target spectrum
//! ISO 8608:1995 classifies roads by the one-sided spatial displacement PSD
//! `Gd(n) = Gd(n0)·(n/n0)^(−w)` with reference spatial frequency
//! `n0 = 0.1` cycles/m and waviness `w = 2`. The geometric mean of class `k`
//! (A = 0 … H = 7) is `Gd(n0) = 16e-6 · 4^k` m³:
//! A 16e-6, B 64e-6, C 256e-6, D 1024e-6, E 4096e-6, F 16384e-6,
//! G 65536e-6, H 262144e-6 m³.
//!
//! # Method: filtered white noise with a low cut-off
//! At constant speed `v` [m/s] the height obeys the first-order filter
//!
//! ```text
//! ż_r(t) = −2π n_c v · z_r(t) + 2π n0 √(Gd(n0) v) · ξ(t)
//! ```
//!
//! where `n_c` is a low spatial cut-off (default [`DEFAULT_CUTOFF`] = 0.01
//! cycles/m, which keeps the variance finite) and `ξ` is Gaussian white noise
//! of *one-sided* PSD 1 (two-sided 1/2, `E[ξ(t)ξ(t+τ)] = δ(τ)/2`): this is the
//! convention under which the filter reproduces ISO 8608. Its one-sided
//! spatial PSD is then exactly
//!
//! ```text
//! G(n) = Gd(n0) · n0² / (n² + n_c²)      (→ Gd(n0)(n0/n)² for n ≫ n_c)
//! ```
//!
//! ([`Iso8608::psd`]), and its stationary variance is
//! `σ² = ∫₀^∞ G(n) dn = π Gd(n0) n0² / (2 n_c)` ([`Iso8608::variance`]).
//!
//! # Discretisation (exact, no integration error)
//! With `α = 2π n_c v`, sampling at `t_k = k·dt` gives the exact AR(1) update
//!
//! ```text
//! z_{k+1} = a z_k + s ε_k,   a = exp(−α dt),   s = σ √(1 − a²),   ε_k ~ N(0, 1) i.i.d.
//! ```
//!
//! (`1 − a²` is computed as `−expm1(−2α dt)` so that small `α dt` loses no
//! digits), started from the stationary law `z_0 = σ ε_{−1}`. The sampled
//! sequence is therefore a *stationary* Gaussian process whose autocovariance
//! is exactly `σ² a^|j|` at every lag, i.e. the continuous process sampled
//! without error, whatever `dt`.
//!
//! # Random numbers
//! One generator per Monte-Carlo run: [`rand_xoshiro::Xoshiro256PlusPlus`]
//! seeded with `seed_from_u64(run_seed(seed, run_index))` (its SplitMix64
//! state expansion), normal deviates by [`rand_distr::StandardNormal`].
//! [`run_seed`] is a SplitMix64 mix of (seed, run index), a bijection in each
//! argument with the other fixed, so distinct runs of one batch never share a
//! stream and a run's profile depends on nothing but (seed, run index, class,
//! speed, cut-off, dt): bit-identical whatever the thread count or chunking.
//! Draw order: `ε_{−1}` (the initial state) first, then one deviate per step.
//!
//! Generation is allocation-free per step ([`Iso8608Stream::next`]);
//! [`Iso8608::generate`] is the same stream collected into a `Vec`.

use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::error::{CoreError, CoreResult};

/// ISO 8608 reference spatial frequency `n0` [cycles/m].
pub const N0: f64 = 0.1;
/// ISO 8608 waviness `w` (the PSD falls as `n^(−w)`).
pub const WAVINESS: f64 = 2.0;
/// Default low spatial cut-off `n_c` of the generating filter [cycles/m].
pub const DEFAULT_CUTOFF: f64 = 0.01;
/// Geometric mean `Gd(n0)` of class A [m³]; class `k` has `16e-6 · 4^k`.
pub const GD_A: f64 = 16e-6;

/// ISO 8608 road class, A (very good) to H (very poor).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RoadClass {
    A,
    B,
    C,
    D,
    E,
    F,
    G,
    H,
}

impl RoadClass {
    /// All classes, A first.
    pub const ALL: [RoadClass; 8] = [
        RoadClass::A,
        RoadClass::B,
        RoadClass::C,
        RoadClass::D,
        RoadClass::E,
        RoadClass::F,
        RoadClass::G,
        RoadClass::H,
    ];

    /// Parse a class letter `"A"` … `"H"` (case-insensitive, surrounding
    /// whitespace ignored). Anything else is `CoreError::InvalidParameter`
    /// naming "road class" and the value.
    pub fn from_letter(s: &str) -> CoreResult<RoadClass> {
        let t = s.trim();
        let class = match t {
            "A" | "a" => RoadClass::A,
            "B" | "b" => RoadClass::B,
            "C" | "c" => RoadClass::C,
            "D" | "d" => RoadClass::D,
            "E" | "e" => RoadClass::E,
            "F" | "f" => RoadClass::F,
            "G" | "g" => RoadClass::G,
            "H" | "h" => RoadClass::H,
            _ => {
                return Err(CoreError::invalid(
                    "road class",
                    format!("{s:?}"),
                    "must be one of the ISO 8608 classes A, B, C, D, E, F, G, H",
                ))
            }
        };
        Ok(class)
    }

    /// `k` = 0 for A … 7 for H.
    pub fn index(self) -> u32 {
        self as u32
    }

    /// The class letter.
    pub fn letter(self) -> char {
        (b'A' + self as u8) as char
    }

    /// Geometric mean `Gd(n0) = 16e-6 · 4^k` [m³] at `n0` = 0.1 cycles/m.
    pub fn gd_n0(self) -> f64 {
        GD_A * f64::from(1u32 << (2 * self.index()))
    }

    /// ISO 8608 class PSD `Gd(n) = Gd(n0) (n/n0)^−2` [m³] (no cut-off).
    /// Infinite at `n = 0`.
    pub fn gd(self, n: f64) -> f64 {
        let r = n / N0;
        self.gd_n0() / (r * r)
    }
}

impl std::str::FromStr for RoadClass {
    type Err = CoreError;
    fn from_str(s: &str) -> CoreResult<Self> {
        RoadClass::from_letter(s)
    }
}

impl std::fmt::Display for RoadClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.letter())
    }
}

const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijection of `u64`.
#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Seed of run `run_index` of a batch seeded `seed`:
///
/// ```text
/// run_seed(seed, i) = mix64( mix64(seed + γ) XOR ((i + 1)·γ) ),   γ = 0x9E3779B97F4A7C15
/// ```
///
/// (wrapping arithmetic, `mix64` the SplitMix64 finaliser). `γ` is odd, so
/// for a fixed `seed` the map `i ↦ run_seed` is a bijection (distinct runs
/// never collide), and likewise in `seed` for a fixed `i`. The run's
/// generator is `Xoshiro256PlusPlus::seed_from_u64(run_seed(seed, i))`.
pub fn run_seed(seed: u64, run_index: u64) -> u64 {
    let h = mix64(seed.wrapping_add(GOLDEN_GAMMA));
    mix64(h ^ run_index.wrapping_add(1).wrapping_mul(GOLDEN_GAMMA))
}

/// The generator a run uses: `Xoshiro256PlusPlus::seed_from_u64(seed)`.
/// Pass `run_seed(batch_seed, run_index)` for Monte-Carlo runs.
pub fn rng_from_seed(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

/// An ISO 8608 road of one class driven at constant speed, generated by the
/// filtered-white-noise method of the module docs. Built only through
/// [`Iso8608::new`], so every instance is valid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iso8608 {
    class: RoadClass,
    speed: f64,
    cutoff: f64,
}

impl Iso8608 {
    /// `speed` [m/s] must be finite and > 0, `cutoff` `n_c` [cycles/m] finite
    /// and > 0 (the stationary variance `π Gd(n0) n0²/(2 n_c)` must also be
    /// finite).
    pub fn new(class: RoadClass, speed: f64, cutoff: f64) -> CoreResult<Self> {
        crate::error::positive("road speed", speed)?;
        crate::error::positive("road cutoff", cutoff)?;
        let road = Iso8608 { class, speed, cutoff };
        let var = road.variance();
        if !var.is_finite() {
            return Err(CoreError::invalid("road cutoff", cutoff, "is so small that the road variance overflows"));
        }
        Ok(road)
    }

    /// [`Iso8608::new`] with `cutoff = DEFAULT_CUTOFF` (0.01 cycles/m).
    pub fn with_default_cutoff(class: RoadClass, speed: f64) -> CoreResult<Self> {
        Iso8608::new(class, speed, DEFAULT_CUTOFF)
    }

    pub fn class(&self) -> RoadClass {
        self.class
    }
    /// Vehicle speed `v` [m/s].
    pub fn speed(&self) -> f64 {
        self.speed
    }
    /// Low spatial cut-off `n_c` [cycles/m].
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }

    /// One-sided spatial PSD [m³] of the generated process at spatial
    /// frequency `n` [cycles/m]: `Gd(n0) n0² / (n² + n_c²)`.
    pub fn psd(&self, n: f64) -> f64 {
        self.class.gd_n0() * N0 * N0 / (n * n + self.cutoff * self.cutoff)
    }

    /// One-sided temporal PSD [m²/Hz] at `f` [Hz] seen by the vehicle:
    /// `psd(f / v) / v`.
    pub fn temporal_psd(&self, f_hz: f64) -> f64 {
        self.psd(f_hz / self.speed) / self.speed
    }

    /// Stationary variance `σ² = π Gd(n0) n0² / (2 n_c)` [m²].
    pub fn variance(&self) -> f64 {
        std::f64::consts::PI * self.class.gd_n0() * N0 * N0 / (2.0 * self.cutoff)
    }

    /// Exact AR(1) coefficients `(a, s)` at step `dt` [s]:
    /// `a = exp(−2π n_c v dt)`, `s = σ √(1 − a²)`.
    pub fn ar_coefficients(&self, dt: f64) -> CoreResult<(f64, f64)> {
        crate::error::positive("dt", dt)?;
        let alpha_dt = 2.0 * std::f64::consts::PI * self.cutoff * self.speed * dt;
        if !alpha_dt.is_finite() {
            return Err(CoreError::invalid("dt", dt, "overflows 2π n_c v dt"));
        }
        let a = (-alpha_dt).exp();
        let one_minus_a2 = -(-2.0 * alpha_dt).exp_m1();
        let s = (self.variance() * one_minus_a2).sqrt();
        Ok((a, s))
    }

    /// A streaming generator of heights `z(t_k)`, `t_k = k·dt`, from the
    /// generator `Xoshiro256PlusPlus::seed_from_u64(seed)`.
    pub fn stream(&self, dt: f64, seed: u64) -> CoreResult<Iso8608Stream> {
        let (a, s) = self.ar_coefficients(dt)?;
        let mut rng = rng_from_seed(seed);
        let e0: f64 = StandardNormal.sample(&mut rng);
        let z = self.variance().sqrt() * e0;
        Ok(Iso8608Stream { a, s, z, k: 0, dt, rng })
    }

    /// The stream of run `run_index` of a batch seeded `seed`
    /// (`self.stream(dt, run_seed(seed, run_index))`).
    pub fn stream_run(&self, dt: f64, seed: u64, run_index: u64) -> CoreResult<Iso8608Stream> {
        self.stream(dt, run_seed(seed, run_index))
    }

    /// `n_samples` heights [m] at `t_k = k·dt`, k = 0 … n_samples−1; exactly
    /// the first `n_samples` values of [`Iso8608::stream`]`(dt, seed)`.
    pub fn generate(&self, dt: f64, n_samples: usize, seed: u64) -> CoreResult<Vec<f64>> {
        let mut stream = self.stream(dt, seed)?;
        let mut out = Vec::new();
        out.try_reserve_exact(n_samples)
            .map_err(|_| CoreError::invalid("n_samples", n_samples, "is too large to allocate"))?;
        out.extend((0..n_samples).map(|_| stream.next()));
        Ok(out)
    }

    /// The profile of run `run_index` of a batch seeded `seed`
    /// (`self.generate(dt, n_samples, run_seed(seed, run_index))`); this is
    /// what the Python `iso8608_profile(..., seed, run_index)` returns.
    pub fn generate_run(&self, dt: f64, n_samples: usize, seed: u64, run_index: u64) -> CoreResult<Vec<f64>> {
        self.generate(dt, n_samples, run_seed(seed, run_index))
    }
}

/// Allocation-free generator of one ISO 8608 profile, one sample per call.
#[derive(Debug, Clone)]
pub struct Iso8608Stream {
    a: f64,
    s: f64,
    z: f64,
    k: u64,
    dt: f64,
    rng: Xoshiro256PlusPlus,
}

impl Iso8608Stream {
    /// The height `z(t_k)` [m] for the current `k`, then advance to `k + 1`.
    #[allow(clippy::should_implement_trait)]
    #[inline]
    pub fn next(&mut self) -> f64 {
        let out = self.z;
        let e: f64 = StandardNormal.sample(&mut self.rng);
        self.z = self.a * self.z + self.s * e;
        self.k += 1;
        out
    }

    /// Fill `out` with the next `out.len()` heights.
    pub fn fill(&mut self, out: &mut [f64]) {
        for x in out.iter_mut() {
            *x = self.next();
        }
    }

    /// Index `k` of the sample the next call to [`Iso8608Stream::next`] returns.
    pub fn index(&self) -> u64 {
        self.k
    }

    /// Time `k·dt` [s] of the sample the next call returns.
    pub fn time(&self) -> f64 {
        self.k as f64 * self.dt
    }

    /// AR(1) coefficient `a`.
    pub fn a(&self) -> f64 {
        self.a
    }

    /// AR(1) innovation scale `s`.
    pub fn s(&self) -> f64 {
        self.s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean_var_r1(x: &[f64]) -> (f64, f64, f64) {
        let n = x.len() as f64;
        let m = x.iter().sum::<f64>() / n;
        let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n;
        let c1 = x.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>() / (n - 1.0);
        (m, var, c1 / var)
    }

    #[test]
    fn iso8608_class_constants() {
        let expect = [16e-6, 64e-6, 256e-6, 1024e-6, 4096e-6, 16384e-6, 65536e-6, 262144e-6];
        for (c, e) in RoadClass::ALL.iter().zip(expect) {
            assert!((c.gd_n0() - e).abs() <= 1e-15 * e, "{c}: {} vs {e}", c.gd_n0());
            assert_eq!(RoadClass::from_letter(&c.letter().to_string()).unwrap(), *c);
            assert_eq!(RoadClass::from_letter(&c.letter().to_ascii_lowercase().to_string()).unwrap(), *c);
            assert_eq!(c.gd(N0), c.gd_n0());
            assert!((c.gd(2.0 * N0) - c.gd_n0() / 4.0).abs() < 1e-18);
        }
        assert_eq!(" C ".parse::<RoadClass>().unwrap(), RoadClass::C);
    }

    #[test]
    fn iso8608_bad_class() {
        for bad in ["Z", "", "AB", "I", "1", "é"] {
            let e = RoadClass::from_letter(bad).unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains("road class"), "{msg}");
            assert!(msg.contains(&format!("{bad:?}")), "{msg}");
        }
    }

    #[test]
    fn iso8608_bad_inputs() {
        use RoadClass::C;
        for v in [0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let e = Iso8608::new(C, v, 0.01).unwrap_err().to_string();
            assert!(e.contains("road speed"), "{e}");
        }
        for nc in [0.0, -0.01, f64::NAN, f64::INFINITY, 1e-320] {
            let e = Iso8608::new(C, 20.0, nc).unwrap_err().to_string();
            assert!(e.contains("road cutoff"), "{e}");
        }
        let r = Iso8608::with_default_cutoff(C, 20.0).unwrap();
        for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
            let e = r.generate(dt, 10, 1).unwrap_err().to_string();
            assert!(e.contains("dt"), "{e}");
            assert!(r.stream(dt, 1).is_err());
        }
        // 2π n_c v dt overflows
        let r = Iso8608::new(RoadClass::A, 1e300, 1e10).unwrap();
        assert!(r.generate(1e300, 3, 0).is_err());
        // absurd sizes are an error, not an abort
        let r = Iso8608::with_default_cutoff(C, 20.0).unwrap();
        assert!(r.generate(1e-3, usize::MAX, 0).is_err());
        assert_eq!(r.generate(1e-3, 0, 0).unwrap().len(), 0);
    }

    #[test]
    fn iso8608_psd_and_variance_formulas() {
        let r = Iso8608::new(RoadClass::C, 20.0, 0.01).unwrap();
        // psd → ISO Gd for n ≫ n_c, and equals Gd(n0)/(1 + (n_c/n0)²) at n0
        for n in [0.5, 1.0, 2.0] {
            let ratio = r.psd(n) / RoadClass::C.gd(n);
            assert!((ratio - 1.0).abs() < 1e-3, "{n}: {ratio}");
        }
        assert!((r.psd(N0) - 256e-6 / 1.01).abs() < 1e-15);
        // variance = ∫ psd dn (midpoint rule on n = n_c tan θ)
        let m = 200_000;
        let mut integral = 0.0;
        for i in 0..m {
            let th = (i as f64 + 0.5) / m as f64 * std::f64::consts::FRAC_PI_2;
            let n = 0.01 * th.tan();
            let dn = 0.01 / th.cos().powi(2) * std::f64::consts::FRAC_PI_2 / m as f64;
            integral += r.psd(n) * dn;
        }
        assert!((integral / r.variance() - 1.0).abs() < 1e-6, "{integral} vs {}", r.variance());
        // temporal PSD: G(f) = G(n)/v at n = f/v
        assert!((r.temporal_psd(4.0) - r.psd(0.2) / 20.0).abs() < 1e-18);
    }

    #[test]
    fn iso8608_variance_and_lag1_match_ar1() {
        // (class, speed, cutoff, dt): a = exp(−2π n_c v dt) from 0.94 to 0.992
        let cases =
            [(RoadClass::C, 20.0, 0.01, 0.05), (RoadClass::A, 10.0, 0.01, 0.02), (RoadClass::H, 30.0, 0.05, 0.001)];
        for (k, &(class, v, nc, dt)) in cases.iter().enumerate() {
            let r = Iso8608::new(class, v, nc).unwrap();
            let (a, _) = r.ar_coefficients(dt).unwrap();
            let n = 1_000_000;
            let x = r.generate_run(dt, n, 2024, k as u64).unwrap();
            let (m, var, r1) = mean_var_r1(&x);
            let sigma2 = r.variance();
            // standard errors of the AR(1) estimators
            let se_var = (2.0 * (1.0 + a * a) / (n as f64 * (1.0 - a * a))).sqrt();
            let se_mean = ((1.0 + a) / ((1.0 - a) * n as f64)).sqrt();
            let se_r1 = ((1.0 - a * a) / n as f64).sqrt();
            let rel = var / sigma2 - 1.0;
            eprintln!(
                "case {k}: a = {a:.5}, var/σ² − 1 = {rel:+.4} (se {se_var:.4}), r1 − a = {:+.2e} (se {se_r1:.1e}), mean/σ = {:+.4}",
                r1 - a,
                m / sigma2.sqrt()
            );
            assert!(rel.abs() < 5.0 * se_var, "case {k}: var {var} vs {sigma2} (rel {rel}, se {se_var})");
            assert!((m / sigma2.sqrt()).abs() < 5.0 * se_mean, "case {k}: mean {m}");
            assert!((r1 - a).abs() < 5.0 * se_r1, "case {k}: r1 {r1} vs a {a} (se {se_r1})");
        }
    }

    #[test]
    fn iso8608_stationary_start() {
        // z_0 over many runs has the stationary variance (not 0)
        let r = Iso8608::new(RoadClass::D, 15.0, 0.01).unwrap();
        let m = 20_000;
        let z0: Vec<f64> = (0..m).map(|i| r.generate_run(1e-3, 1, 7, i).unwrap()[0]).collect();
        let var = z0.iter().map(|z| z * z).sum::<f64>() / m as f64;
        let se = (2.0 / m as f64).sqrt();
        assert!((var / r.variance() - 1.0).abs() < 5.0 * se, "{var} vs {}", r.variance());
    }

    #[test]
    fn iso8608_determinism() {
        let r = Iso8608::new(RoadClass::C, 20.0, 0.01).unwrap();
        let a = r.generate_run(1e-4, 5000, 42, 3).unwrap();
        let b = r.generate_run(1e-4, 5000, 42, 3).unwrap();
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        let c = r.generate_run(1e-4, 5000, 42, 4).unwrap();
        let d = r.generate_run(1e-4, 5000, 43, 3).unwrap();
        assert!(a.iter().zip(&c).all(|(x, y)| x != y));
        assert!(a.iter().zip(&d).all(|(x, y)| x != y));
        // prefix property and stream == generate
        let short = r.generate_run(1e-4, 100, 42, 3).unwrap();
        assert!(short.iter().zip(&a).all(|(x, y)| x.to_bits() == y.to_bits()));
        let mut s = r.stream_run(1e-4, 42, 3).unwrap();
        let mut buf = vec![0.0; 2500];
        s.fill(&mut buf);
        assert_eq!(s.index(), 2500);
        assert!((s.time() - 0.25).abs() < 1e-12);
        for (k, y) in a.iter().enumerate().skip(2500) {
            assert_eq!(s.next().to_bits(), y.to_bits(), "k = {k}");
        }
        assert!(buf.iter().zip(&a).all(|(x, y)| x.to_bits() == y.to_bits()));
        // generate(seed) is generate_run's primitive
        let e = r.generate(1e-4, 10, run_seed(42, 3)).unwrap();
        assert!(e.iter().zip(&a).all(|(x, y)| x.to_bits() == y.to_bits()));
    }

    #[test]
    fn iso8608_run_seed_is_injective_and_pinned() {
        let mut seen = std::collections::HashSet::new();
        for seed in [0u64, 1, 42, u64::MAX] {
            for i in 0..10_000u64 {
                assert!(seen.insert(run_seed(seed, i)), "collision at ({seed}, {i})");
            }
        }
        // pinned values: the mixing is part of the reproducibility contract
        // (a change here, e.g. from a rand_distr upgrade, changes every stored result)
        assert_eq!(run_seed(0, 0), 0x0397_ab29_7406_81d9);
        assert_eq!(run_seed(42, 3), 0xf63e_0a72_5bfd_333f);
        let r = Iso8608::new(RoadClass::C, 20.0, 0.01).unwrap();
        let z = r.generate_run(1e-3, 3, 42, 3).unwrap();
        let bits: Vec<u64> = z.iter().map(|v| v.to_bits()).collect();
        assert_eq!(bits, [13796527196220388224, 13794989216583028409, 13792335697652742102]);
        let x = rng_from_seed(run_seed(1, 2));
        let y = rng_from_seed(run_seed(1, 2));
        assert_eq!(format!("{x:?}"), format!("{y:?}"));
    }
}
