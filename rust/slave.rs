//! Adaptive backstepping slave law (docs/model.md sec. 6; seed eqs. 31-33,
//! corrected: the seed's "gamma x6 w0" is the valve gain varsigma, and its
//! "alpha S (x2 - x4)" is alpha S (x3 - x4)).

use crate::error::{finite, nonnegative, positive, CoreError, CoreResult};
use crate::plant::{Gain, State};

/// Parameters of the master-slave law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlaveParams {
    /// Master gain: u_hat = K x1..x5 (seed eq. 30), in m sqrt(Pa) per state unit.
    pub k: Gain,
    /// Error decay rate h1 [1/s] (seed eq. 32).
    pub h1: f64,
    /// Adaptation gain gamma_tau (seed eq. 33).
    pub gamma_tau: f64,
    /// Initial estimate of the valve time constant [s].
    pub tau_hat0: f64,
    /// Projection bounds for tau_hat [s].
    pub tau_min: f64,
    pub tau_max: f64,
}

impl SlaveParams {
    pub fn validated(self) -> CoreResult<Self> {
        for i in 0..5 {
            finite(&format!("K[{i}]"), self.k[i])?;
        }
        positive("h1", self.h1)?;
        nonnegative("gamma_tau", self.gamma_tau)?;
        positive("tau_min", self.tau_min)?;
        positive("tau_max", self.tau_max)?;
        if self.tau_min > self.tau_max {
            return Err(CoreError::invalid("tau_bounds", format!("({}, {})", self.tau_min, self.tau_max), "must satisfy min <= max"));
        }
        positive("tau_hat0", self.tau_hat0)?;
        if self.tau_hat0 < self.tau_min || self.tau_hat0 > self.tau_max {
            return Err(CoreError::invalid(
                "tau_hat0",
                self.tau_hat0,
                format!("must lie in tau_bounds ({}, {})", self.tau_min, self.tau_max),
            ));
        }
        Ok(self)
    }
}

/// What the slave law computes at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlaveOutput {
    /// Valve input u (M13).
    pub u: f64,
    /// Tracking error e = x6 w0 - u_hat_d (M10).
    pub e: f64,
    /// nu = -h1 e + |x6| Phi / (2 w0) + d/dt u_hat_d (M12).
    pub nu: f64,
    /// d/dt tau_hat = -gamma_tau e nu before projection (M14).
    pub tau_hat_dot: f64,
}

#[allow(clippy::too_many_arguments)]
/// The law. `phi_coef` are (beta/eta, alpha S, varsigma) so that
/// Phi = -beta x5/eta - alpha S (x3 - x4) + varsigma x6 w0 = x5'/eta (M11).
#[inline(always)]
pub fn slave_law(
    p: &SlaveParams,
    x: &State,
    w0: f64,
    beta_over_eta: f64,
    alpha_s: f64,
    sigma: f64,
    ud: f64,
    ud_dot: f64,
    tau_hat: f64,
) -> SlaveOutput {
    let v = x[5] * w0;
    let e = v - ud;
    let phi = -beta_over_eta * x[4] - alpha_s * (x[2] - x[3]) + sigma * v;
    let nu = -p.h1 * e + x[5].abs() * phi / (2.0 * w0) + ud_dot;
    let u = x[5] + tau_hat / w0 * nu;
    SlaveOutput { u, e, nu, tau_hat_dot: -p.gamma_tau * e * nu }
}

/// One explicit step of the adaptation with projection onto [tau_min, tau_max]:
/// the discrete form of the projection operator (the update is stopped at a
/// bound it pushes against), held over the step like the control.
#[inline(always)]
pub fn adapt(p: &SlaveParams, tau_hat: f64, tau_hat_dot: f64, dt: f64) -> f64 {
    (tau_hat + dt * tau_hat_dot).clamp(p.tau_min, p.tau_max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> SlaveParams {
        SlaveParams { k: Gain::zeros(), h1: 100.0, gamma_tau: 1e-3, tau_hat0: 0.03, tau_min: 0.01, tau_max: 0.1 }
    }

    /// With tau_hat = tau, the law makes e' = -h1 e exactly (seed eq. 34, corrected):
    /// check e' computed from the plant equations by hand.
    #[test]
    fn error_dynamics_are_minus_h1_e() {
        let (ps, eta, alpha, s, beta, sigma, tau) = (1.0e7, 1e-7, 4.5e13, 3.35e-4, 1.0, 1.5e9, 1.0 / 30.0);
        let p = params();
        let x = State::new(0.01, 0.0, 0.2, -0.3, 0.02, 2e-4);
        let w0 = (ps - x[4] / eta).sqrt();
        let (ud, ud_dot) = (0.3, -2.0);
        let o = slave_law(&p, &x, w0, beta / eta, alpha * s, sigma, ud, ud_dot, tau);
        // e' = x6' w0 + x6 w0' - ud', with w0' = -sgn(x6) x5' / (2 eta w0).
        let x5d = -beta * x[4] - eta * alpha * s * (x[2] - x[3]) + eta * sigma * x[5] * w0;
        let x6d = (o.u - x[5]) / tau;
        let w0d = -x5d / (2.0 * eta * w0);
        let edot = x6d * w0 + x[5] * w0d - ud_dot;
        assert!((edot + p.h1 * o.e).abs() < 1e-9 * (p.h1 * o.e).abs().max(1.0), "{edot} vs {}", -p.h1 * o.e);
    }

    #[test]
    fn projection_holds_bounds() {
        let p = params();
        assert_eq!(adapt(&p, 0.09, 1e3, 1e-4), 0.1);
        assert_eq!(adapt(&p, 0.011, -1e3, 1e-4), 0.01);
        assert_eq!(adapt(&p, 0.05, 1.0, 1e-4), 0.05 + 1e-4);
    }

    #[test]
    fn validation() {
        let mut p = params();
        p.tau_hat0 = 0.5;
        assert!(p.validated().is_err());
        let mut p = params();
        p.k[2] = f64::NAN;
        assert!(p.validated().is_err());
    }
}
