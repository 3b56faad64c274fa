//! Road preview (docs/model.md M41, docs/preview.md sec. 4–6): a sensor that
//! measures the road height ahead of the wheel, and the master's feedforward
//! u_ff,k = −Σ_j F_j ξ_{k+j} on the road model's held white samples.
//!
//! The road model of the preview design (M29) has the height as its state, so
//! the white sample held over controller period i is, exactly for the sampled
//! model, ξ_i = ω_c (z_{i+1} − a z_i) / (1 − a), a = e^{−ω_c h} ((z_{i+1} − z_i)/h
//! for ω_c = 0), from the previewed heights z_i at the sample points. The
//! sensor reads point i once, when it enters the window N samples ahead, and the
//! register keeps what it read: its noise is one draw per point, its offset a
//! constant, and a speed-estimate error reads every point `shift_steps` steps
//! late (> 0) or early (< 0), clamped at the run's start.
//!
//! The previewed road is read through a second [`RoadFeed`] of the same road,
//! running N samples ahead of the wheel, so the run holds O(N + block) values
//! whatever its length, and an ISO 8608 road is the same stream the wheel sees.
//! Its noise is seeded like the sensors' (rust/sensors.rs): the run's
//! generator `long_jump()`ed three times, a stream of its own.

use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::error::{finite, nonnegative, CoreError, CoreResult};
use crate::iso8608::{rng_from_seed, run_seed};
use crate::road::{Road, RoadFeed};

/// Most preview gains (taps) accepted: 10 s at 1 kHz.
pub const MAX_TAPS: usize = 10_000;

/// What the preview master needs (validated by [`Preview::validated`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Preview {
    /// F_j, j = 0..N−1, on ξ_k .. ξ_{k+N−1} [m·√Pa per m/s]; N = tp / h.
    pub gains: Vec<f64>,
    /// Controller period h in steps of dt (≥ 1): the feedforward is held over it.
    pub period_steps: usize,
    /// ω_c of the design's road model [1/s] (≥ 0; M29).
    pub cutoff_rate: f64,
    /// Height noise RMS [m] (≥ 0), one draw per previewed point.
    pub noise: f64,
    /// Height offset [m].
    pub offset: f64,
    /// The speed-estimate error as a shift of every read point [steps of dt].
    pub shift_steps: i64,
    /// The first point the sensor does not deliver (the preview lost: occlusion, a fault;
    /// `u64::MAX`: never). From it on the register drains (M41a).
    pub lost_point: u64,
    /// The run's seed and index (the noise stream).
    pub seed: u64,
    pub run_index: u64,
}

impl Preview {
    /// Every field checked, naming it.
    pub fn validated(&self) -> CoreResult<&Self> {
        let n = self.gains.len();
        if n == 0 || n > MAX_TAPS {
            return Err(CoreError::invalid(
                "preview gains",
                format!("{n} values"),
                format!("must have 1 to {MAX_TAPS}"),
            ));
        }
        if let Some(i) = self.gains.iter().position(|g| !g.is_finite()) {
            return Err(CoreError::invalid(format!("preview gains[{i}]"), self.gains[i], "must be finite"));
        }
        if self.period_steps == 0 {
            return Err(CoreError::invalid("preview period_steps", 0, "must be >= 1"));
        }
        nonnegative("preview cutoff_rate", self.cutoff_rate)?;
        nonnegative("preview noise", self.noise)?;
        finite("preview offset", self.offset)?;
        if self.shift_steps.unsigned_abs() as usize > n * self.period_steps {
            return Err(CoreError::invalid(
                "preview shift_steps",
                self.shift_steps,
                "must be at most the preview window in steps (a speed error below 100 %)",
            ));
        }
        Ok(self)
    }

    /// The fields checked, and a profile road long enough for a run of `n_steps` and the
    /// window read ahead of it (what [`PreviewRun::new`] needs, without building it).
    pub fn check_road(&self, road: &Road, n_steps: usize) -> CoreResult<()> {
        self.validated()?;
        let extra = self.extra_steps();
        if let Road::Profile { heights } = road {
            if heights.len() < n_steps + extra + 1 {
                return Err(CoreError::invalid(
                    "profile length",
                    heights.len(),
                    format!(
                        "is shorter than the run with its preview: n_steps + 1 = {} samples and the window read \
                         ahead, {extra} more (the profile must cover t_end + tp + h)",
                        n_steps + 1
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Steps of dt the road must cover beyond a run of `n_steps`: the window, a period and the shift.
    pub fn extra_steps(&self) -> usize {
        (self.gains.len() + 1) * self.period_steps + self.shift_steps.max(0) as usize + 1
    }
}

/// The preview of one run: the feed ahead of the wheel, the register of ξ, the held feedforward.
#[derive(Clone, Debug)]
pub struct PreviewRun<'a> {
    spec: &'a Preview,
    feed: RoadFeed<'a>,
    buf: Vec<[f64; 4]>,
    /// The next step the feed gives, and the height at step 0 (the clamp of early reads).
    pos: usize,
    h0: f64,
    /// The next point to read, and the previewed height of the last one read.
    point: usize,
    z_last: f64,
    /// ξ of the last N intervals (a ring: ξ_i at i mod N).
    xi: Vec<f64>,
    pushed: usize,
    a: f64,
    scale: f64,
    rng: Xoshiro256PlusPlus,
    held: f64,
}

impl<'a> PreviewRun<'a> {
    /// The preview of a run of `n_steps` at `dt` on `road`, its register filled up to the first sample.
    pub fn new(spec: &'a Preview, road: &'a Road, dt: f64, n_steps: usize) -> CoreResult<Self> {
        spec.check_road(road, n_steps)?;
        let feed = road.feed(dt, n_steps + spec.extra_steps())?;
        let h = spec.period_steps as f64 * dt;
        let wc = spec.cutoff_rate;
        let (a, scale) = if wc > 0.0 {
            let a = (-wc * h).exp();
            (a, wc / (1.0 - a))
        } else {
            (1.0, 1.0 / h)
        };
        let mut rng = rng_from_seed(run_seed(spec.seed, spec.run_index));
        for _ in 0..3 {
            rng.long_jump();
        }
        let n = spec.gains.len();
        let mut p = PreviewRun {
            spec,
            feed,
            buf: vec![[0.0; 4]; spec.period_steps.max(1)],
            pos: 0,
            h0: 0.0,
            point: 0,
            z_last: 0.0,
            xi: vec![0.0; n],
            pushed: 0,
            a,
            scale,
            rng,
            held: 0.0,
        };
        p.feed.fill(&mut p.buf[..1]);
        (p.pos, p.h0) = (1, p.buf[0][0]);
        p.z_last = p.read();
        // ξ_0 .. ξ_{N−2}: the sample at step 0 pushes ξ_{N−1} (`demand`)
        for _ in 0..n - 1 {
            p.push();
        }
        Ok(p)
    }

    /// The previewed height of the next point: the road at its step, with the sensor's errors.
    fn read(&mut self) -> f64 {
        let j = (self.point * self.spec.period_steps) as i64 + self.spec.shift_steps;
        self.point += 1;
        let z = if j < self.pos as i64 {
            self.h0 // only a read before the run's start (a negative shift), or the first
        } else {
            let cnt = j as usize - self.pos + 1;
            if self.buf.len() < cnt {
                self.buf.resize(cnt, [0.0; 4]);
            }
            self.feed.fill(&mut self.buf[..cnt]);
            self.pos += cnt;
            self.buf[cnt - 1][0]
        };
        let e: f64 = StandardNormal.sample(&mut self.rng);
        z + self.spec.offset + self.spec.noise * e
    }

    /// ξ of the next interval into the register: 0 (its mean) once the sensor is lost (M41a).
    fn push(&mut self) {
        let n = self.xi.len();
        let xi = if self.point as u64 >= self.spec.lost_point {
            self.point += 1;
            0.0
        } else {
            let z = self.read();
            let xi = self.scale * (z - self.a * self.z_last);
            self.z_last = z;
            xi
        };
        self.xi[self.pushed % n] = xi;
        self.pushed += 1;
    }

    /// The feedforward at step k (M41): recomputed at each controller sample, held between.
    /// Called once per step, in order.
    #[inline]
    pub fn demand(&mut self, k: usize) -> f64 {
        if k.is_multiple_of(self.spec.period_steps) {
            self.push();
            // ξ_{k/m}, the oldest, sits at `first`: the ring is two slices, ξ[first..] then ξ[..first],
            // so the sum is two plain dot products (no index arithmetic per tap)
            let n = self.xi.len();
            let first = (self.pushed - n) % n;
            let (g_old, g_new) = self.spec.gains.split_at(n - first);
            self.held = -(dot(g_old, &self.xi[first..]) + dot(g_new, &self.xi[..first]));
        }
        self.held
    }
}

/// Σ g_i x_i in four interleaved partial sums (a fixed order: the same bits on every machine),
/// which the compiler keeps in vector registers.
#[inline]
#[allow(clippy::needless_range_loop)] // the four lanes, by index as in the sum
fn dot(g: &[f64], x: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (gc, xc) = (g.chunks_exact(4), x.chunks_exact(4));
    let (gr, xr) = (gc.remainder(), xc.remainder());
    for (a, b) in gc.zip(xc) {
        for i in 0..4 {
            acc[i] += a[i] * b[i];
        }
    }
    let tail: f64 = gr.iter().zip(xr).map(|(a, b)| a * b).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(gains: Vec<f64>, m: usize, wc: f64) -> Preview {
        Preview {
            gains,
            period_steps: m,
            cutoff_rate: wc,
            noise: 0.0,
            offset: 0.0,
            shift_steps: 0,
            lost_point: u64::MAX,
            seed: 1,
            run_index: 0,
        }
    }

    #[test]
    fn a_lost_preview_drains_its_register() {
        // on the ramp every xi is 1; points from 10 on are lost, so xi_9 (points 9 and 10) on
        // are 0: at sample k the register holds xi_k .. xi_{k+N-1}, u = -sum of the gains before
        let dt = 1e-3;
        let road = Road::profile((0..400).map(|k| k as f64 * dt).collect()).unwrap();
        let s = Preview { lost_point: 10, ..spec(vec![1.0, 2.0, 0.5, 4.0], 1, 0.0) };
        let mut p = PreviewRun::new(&s, &road, dt, 100).unwrap();
        for k in 0..20 {
            let want: f64 = s.gains.iter().enumerate().filter(|(j, _)| k + j < 9).map(|(_, g)| -g).sum();
            assert!((p.demand(k) - want).abs() < 1e-12, "{k}");
        }
    }

    #[test]
    fn a_ramp_gives_its_slope_at_every_tap() {
        // z = t on a profile: xi = (z_{i+1} - z_i) / h = 1 with w_c = 0, so u = -sum F
        let dt = 1e-3;
        let road = Road::profile((0..400).map(|k| k as f64 * dt).collect()).unwrap();
        let s = spec(vec![1.0, 2.0, 0.5], 2, 0.0);
        let mut p = PreviewRun::new(&s, &road, dt, 100).unwrap();
        for k in 0..100 {
            assert!((p.demand(k) + 3.5).abs() < 1e-9, "{k}");
        }
    }

    #[test]
    fn the_register_holds_the_road_n_samples_ahead() {
        // one gain on the last tap: u_k = -xi_{k+N-1}, the interval (k+N-1) h .. (k+N) h
        let dt = 1e-3;
        let heights: Vec<f64> = (0..300).map(|k| ((k as f64) * 0.05).sin()).collect();
        let road = Road::profile(heights.clone()).unwrap();
        let (n, m) = (4, 3);
        let mut g = vec![0.0; n];
        g[n - 1] = 1.0;
        let s = spec(g, m, 0.0);
        let mut p = PreviewRun::new(&s, &road, dt, 150).unwrap();
        for k in 0..150 {
            let i = k / m + n - 1;
            let want = -(heights[(i + 1) * m] - heights[i * m]) / (m as f64 * dt);
            assert!((p.demand(k) - want).abs() < 1e-9, "{k}");
        }
    }

    #[test]
    fn a_short_profile_and_bad_fields_are_refused_by_name() {
        let road = Road::profile(vec![0.0; 50]).unwrap();
        let s = spec(vec![1.0; 10], 1, 0.0);
        assert!(PreviewRun::new(&s, &road, 1e-3, 45).unwrap_err().to_string().contains("profile length"));
        let bad = Preview { noise: -1.0, ..spec(vec![1.0], 1, 0.0) };
        assert!(bad.validated().unwrap_err().to_string().contains("preview noise"));
        let bad = Preview { gains: vec![f64::NAN], ..spec(vec![1.0], 1, 0.0) };
        assert!(bad.validated().unwrap_err().to_string().contains("preview gains[0]"));
        let bad = Preview { shift_steps: -20, ..spec(vec![1.0; 2], 5, 0.0) };
        assert!(bad.validated().unwrap_err().to_string().contains("shift_steps"));
    }
}
