//! Input delay (docs/model.md sec. 5): the master's output u_hat = K x and its
//! exact derivative K x' enter a ring buffer of n = delay/dt entries, so the
//! slave sees u_hat_d(t) = K x(t - tau) and d/dt u_hat_d = K x'(t - tau)
//! (seed eq. 11) with no finite differences.

use crate::error::{CoreError, CoreResult};
use crate::limits::MAX_DELAY_STEPS;

/// Number of steps in `delay`, which must be a whole multiple of `dt`.
pub fn delay_steps(delay: f64, dt: f64) -> CoreResult<usize> {
    if !delay.is_finite() || delay < 0.0 {
        return Err(CoreError::invalid("delay", delay, "must be finite and >= 0"));
    }
    let n = (delay / dt).round();
    // Relative tolerance: 0.005 / 1e-4 is 49.99999... in binary.
    if (delay / dt - n).abs() > 1e-9 * n.max(1.0) {
        return Err(CoreError::invalid("delay", delay, format!("must be a whole multiple of dt = {dt}")));
    }
    if n > MAX_DELAY_STEPS as f64 {
        return Err(CoreError::invalid("delay", delay, format!("is more than {MAX_DELAY_STEPS} steps of dt")));
    }
    Ok(n as usize)
}

/// A ring buffer of (value, derivative) pairs, n steps deep. The history before
/// t = 0 is zero: the master is silent before the run starts.
#[derive(Clone, Debug)]
pub struct DelayLine {
    buf: Vec<(f64, f64)>,
    head: usize,
}

impl DelayLine {
    pub fn new(n: usize) -> Self {
        DelayLine { buf: vec![(0.0, 0.0); n], head: 0 }
    }

    pub fn len(&self) -> usize {
        self.buf.len()
    }

    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Push the pair of this step, return the pair of n steps ago.
    #[inline(always)]
    pub fn push(&mut self, v: (f64, f64)) -> (f64, f64) {
        if self.buf.is_empty() {
            return v;
        }
        let out = std::mem::replace(&mut self.buf[self.head], v);
        self.head += 1;
        if self.head == self.buf.len() {
            self.head = 0;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn returns_value_n_steps_ago() {
        let n = 7;
        let mut d = DelayLine::new(n);
        for k in 0..50usize {
            let out = d.push((k as f64, -(k as f64)));
            if k < n {
                assert_eq!(out, (0.0, 0.0));
            } else {
                assert_eq!(out, ((k - n) as f64, -((k - n) as f64)));
            }
        }
    }

    #[test]
    fn zero_delay_is_identity() {
        let mut d = DelayLine::new(0);
        assert_eq!(d.push((3.0, 4.0)), (3.0, 4.0));
    }

    #[test]
    fn delay_steps_validation() {
        assert_eq!(delay_steps(0.005, 1e-4).unwrap(), 50);
        assert_eq!(delay_steps(0.0, 1e-4).unwrap(), 0);
        assert!(delay_steps(0.00015, 1e-4).is_err());
        assert!(delay_steps(-1e-3, 1e-4).is_err());
        assert!(delay_steps(f64::NAN, 1e-4).is_err());
    }
}
