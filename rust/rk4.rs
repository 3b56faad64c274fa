//! Classical fixed-step fourth-order Runge-Kutta (docs/model.md sec. 7).
//! The input is held over the step by the caller; the road enters at the
//! stage times through the closure's `stage` argument (0, 1/2, 1/2, 1).

use nalgebra::SVector;

/// One RK4 step of x' = f(stage, x), where `stage` is the fraction of the step
/// (0, 0.5 or 1) at which f is evaluated.
#[inline(always)]
pub fn rk4_step<const N: usize, F>(f: F, x: &SVector<f64, N>, dt: f64) -> SVector<f64, N>
where
    F: Fn(usize, &SVector<f64, N>) -> SVector<f64, N>,
{
    let k1 = f(0, x);
    rk4_finish(f, x, k1, dt)
}

/// The rest of an RK4 step when the first stage k1 = f(0, x) is already known
/// (the closed loop computes it anyway for the delayed derivative).
/// Stage index: 0 = start, 1 = midpoint, 2 = end.
#[inline(always)]
pub fn rk4_finish<const N: usize, F>(f: F, x: &SVector<f64, N>, k1: SVector<f64, N>, dt: f64) -> SVector<f64, N>
where
    F: Fn(usize, &SVector<f64, N>) -> SVector<f64, N>,
{
    let h2 = 0.5 * dt;
    let k2 = f(1, &(x + k1 * h2));
    let k3 = f(1, &(x + k2 * h2));
    let k4 = f(2, &(x + k3 * dt));
    x + (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SMatrix, SVector};

    /// RK4 on x' = A x against the matrix exponential, and its 4th order.
    #[test]
    fn linear_system_vs_matrix_exponential() {
        let a = SMatrix::<f64, 3, 3>::new(-0.5, 2.0, 0.0, -2.0, -0.5, 0.3, 0.1, 0.0, -1.0);
        let x0 = SVector::<f64, 3>::new(1.0, -0.5, 0.25);
        let t_end = 2.0;
        let exact = (a * t_end).exp() * x0;
        let run = |n: usize| {
            let dt = t_end / n as f64;
            let mut x = x0;
            for _ in 0..n {
                x = rk4_step(|_, y| a * y, &x, dt);
            }
            (x - exact).norm()
        };
        let e1 = run(50);
        let e2 = run(100);
        assert!(e2 < 1e-7, "error {e2}");
        let ratio = e1 / e2;
        assert!((ratio - 16.0).abs() < 1.0, "order ratio {ratio}");
    }
}
