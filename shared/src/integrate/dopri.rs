//! Adaptive Dormand-Prince 5(4) with PI step-size control, and its
//! continuous extension for outputs between steps.
//!
//! Written here rather than taken from a crate: the stepper is 100 lines,
//! and the re-integration that certifies every point needs to own its
//! error control and its outputs (the Rust ODE crates we looked at fix
//! their own output handling and state types).

/// Why an adaptive integration stopped early.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum IntegrationError {
    #[error("step size underflow at t = {t} (h = {h:e})")]
    StepUnderflow { t: f64, h: f64 },
    #[error("more than {max_steps} steps between t = {t0} and t = {t1}")]
    TooManySteps { max_steps: usize, t0: f64, t1: f64 },
    #[error("non-finite state at t = {t}")]
    NonFinite { t: f64 },
}

/// Tolerances and limits.
#[derive(Debug, Clone, Copy)]
pub struct Tolerance {
    pub rtol: f64,
    pub atol: f64,
    pub max_steps: usize,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self {
            rtol: 1e-10,
            atol: 1e-10,
            max_steps: 200_000,
        }
    }
}

const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Error coefficients: b - b*, with b* the embedded 4th-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

// Hairer's continuous extension of DOPRI5 (4th order, dense output).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Integrates y' = f(t, y) from t0 to t1 in place; returns the number of
/// accepted steps.
pub fn integrate<F>(
    f: F,
    t0: f64,
    t1: f64,
    y: &mut [f64],
    tol: Tolerance,
) -> Result<usize, IntegrationError>
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    integrate_dense(f, t0, t1, y, tol, &[], |_, _| {})
}

/// As [`integrate`], and calls `output(t, y(t))` at each of `times`
/// (inside (t0, t1), in the direction of integration) from the continuous
/// extension of the step that spans it. The steps are the error control's
/// own: outputs do not cut them. The interpolant is of 4th order, so
/// outputs are less accurate than the steps' ends (the `simulate` tests
/// bound both against a tighter re-integration). Forcing a
/// step end at every output instead (one step each at 2,000 outputs of a
/// booster flight) was most of a re-integration's work (BENCHMARKS.md).
pub fn integrate_dense<F, O>(
    mut f: F,
    t0: f64,
    t1: f64,
    y: &mut [f64],
    tol: Tolerance,
    times: &[f64],
    mut output: O,
) -> Result<usize, IntegrationError>
where
    F: FnMut(f64, &[f64], &mut [f64]),
    O: FnMut(f64, &[f64]),
{
    let n = y.len();
    if t1 == t0 {
        return Ok(0);
    }
    let dir = (t1 - t0).signum();
    let span = (t1 - t0).abs();
    let mut k = vec![vec![0.0; n]; 7];
    let mut tmp = vec![0.0; n];
    let mut ynew = vec![0.0; n];
    let mut t = t0;
    f(t, y, &mut k[0]);
    // Initial step from the derivative's magnitude.
    let d0 = rms(y, y, tol);
    let d1 = rms(&k[0], y, tol);
    let mut h = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    h = h.min(span).max(1e-12 * span);
    let mut err_prev: f64 = 1e-4;
    let mut steps = 0usize;
    let mut tries = 0usize;
    let mut next_output = 0usize;
    let mut dense = vec![0.0; n];
    while (t1 - t) * dir > 1e-14 * span.max(1.0) {
        tries += 1;
        if tries > tol.max_steps {
            return Err(IntegrationError::TooManySteps {
                max_steps: tol.max_steps,
                t0,
                t1,
            });
        }
        if h > (t1 - t).abs() {
            h = (t1 - t).abs();
        }
        let hs = h * dir;
        stage(&mut tmp, y, hs, &k, &[A21]);
        f(t + C2 * hs, &tmp, &mut k[1]);
        stage(&mut tmp, y, hs, &k, &[A31, A32]);
        f(t + C3 * hs, &tmp, &mut k[2]);
        stage(&mut tmp, y, hs, &k, &[A41, A42, A43]);
        f(t + C4 * hs, &tmp, &mut k[3]);
        stage(&mut tmp, y, hs, &k, &[A51, A52, A53, A54]);
        f(t + C5 * hs, &tmp, &mut k[4]);
        stage(&mut tmp, y, hs, &k, &[A61, A62, A63, A64, A65]);
        f(t + hs, &tmp, &mut k[5]);
        for i in 0..n {
            ynew[i] = y[i]
                + hs * (B1 * k[0][i] + B3 * k[2][i] + B4 * k[3][i] + B5 * k[4][i] + B6 * k[5][i]);
        }
        f(t + hs, &ynew, &mut k[6]);
        let mut err = 0.0;
        for i in 0..n {
            let e = hs
                * (E1 * k[0][i]
                    + E3 * k[2][i]
                    + E4 * k[3][i]
                    + E5 * k[4][i]
                    + E6 * k[5][i]
                    + E7 * k[6][i]);
            let sc = tol.atol + tol.rtol * y[i].abs().max(ynew[i].abs());
            err += (e / sc).powi(2);
        }
        let err = (err / n as f64).sqrt();
        if !err.is_finite() {
            if h < 1e-14 * span.max(1.0) {
                return Err(IntegrationError::NonFinite { t });
            }
            h *= 0.1;
            continue;
        }
        if err <= 1.0 {
            // Outputs inside this step, from its continuous extension.
            while next_output < times.len() && (times[next_output] - (t + hs)) * dir <= 0.0 {
                let theta = (times[next_output] - t) / hs;
                let theta1 = 1.0 - theta;
                for i in 0..n {
                    let diff = ynew[i] - y[i];
                    let bspl = hs * k[0][i] - diff;
                    let last = diff - hs * k[6][i] - bspl;
                    let fifth = hs
                        * (D1 * k[0][i]
                            + D3 * k[2][i]
                            + D4 * k[3][i]
                            + D5 * k[4][i]
                            + D6 * k[5][i]
                            + D7 * k[6][i]);
                    dense[i] =
                        y[i] + theta * (diff + theta1 * (bspl + theta * (last + theta1 * fifth)));
                }
                output(times[next_output], &dense);
                next_output += 1;
            }
            t += hs;
            y.copy_from_slice(&ynew);
            k.swap(0, 6);
            steps += 1;
            // PI controller (Hairer's constants for order 5).
            let fac = 0.9 * err.max(1e-10).powf(-0.7 / 5.0) * err_prev.powf(0.4 / 5.0);
            h *= fac.clamp(0.2, 10.0);
            err_prev = err.max(1e-4);
        } else {
            h *= (0.9 * err.powf(-0.2)).max(0.2);
        }
        if h < 1e-14 * span.max(1.0) {
            return Err(IntegrationError::StepUnderflow { t, h });
        }
    }
    Ok(steps)
}

fn stage(out: &mut [f64], y: &[f64], h: f64, k: &[Vec<f64>], a: &[f64]) {
    for i in 0..y.len() {
        let mut s = 0.0;
        for (j, aj) in a.iter().enumerate() {
            s += aj * k[j][i];
        }
        out[i] = y[i] + h * s;
    }
}

fn rms(v: &[f64], y: &[f64], tol: Tolerance) -> f64 {
    let s: f64 = v
        .iter()
        .zip(y)
        .map(|(a, b)| (a / (tol.atol + tol.rtol * b.abs())).powi(2))
        .sum();
    (s / v.len().max(1) as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harmonic_oscillator_to_tolerance() {
        let mut y = [1.0, 0.0];
        let tol = Tolerance {
            rtol: 1e-11,
            atol: 1e-12,
            max_steps: 100_000,
        };
        integrate(
            |_, y, d| {
                d[0] = y[1];
                d[1] = -y[0];
            },
            0.0,
            10.0,
            &mut y,
            tol,
        )
        .unwrap();
        assert!((y[0] - 10f64.cos()).abs() < 1e-9);
        assert!((y[1] + 10f64.sin()).abs() < 1e-9);
    }

    /// Outputs from the continuous extension match the exact solution to
    /// the tolerance's order, the steps are the error control's own (far
    /// fewer than the outputs), and the end state is the one `integrate`
    /// gives.
    #[test]
    fn dense_outputs_match_the_exact_solution() {
        let tol = Tolerance {
            rtol: 1e-9,
            atol: 1e-9,
            max_steps: 100_000,
        };
        let rhs = |_: f64, y: &[f64], d: &mut [f64]| {
            d[0] = y[1];
            d[1] = -y[0];
        };
        let times: Vec<f64> = (1..2_000).map(|i| 10.0 * i as f64 / 2_000.0).collect();
        let mut y = [1.0, 0.0];
        let mut seen = Vec::new();
        let steps = integrate_dense(rhs, 0.0, 10.0, &mut y, tol, &times, |t, y| {
            seen.push((t, y[0], y[1]));
        })
        .unwrap();
        assert_eq!(seen.len(), times.len());
        let worst = seen
            .iter()
            .map(|&(t, a, b)| (a - t.cos()).abs().max((b + t.sin()).abs()))
            .fold(0.0, f64::max);
        assert!(worst < 1e-7, "worst output error {worst:e}");
        assert!(steps * 10 < times.len(), "{steps} steps");
        let mut plain = [1.0, 0.0];
        integrate(rhs, 0.0, 10.0, &mut plain, tol).unwrap();
        assert_eq!(y, plain, "outputs do not change the steps");
        // Backwards, too.
        let back: Vec<f64> = times.iter().rev().copied().collect();
        let mut z = y;
        let mut worst_back: f64 = 0.0;
        integrate_dense(rhs, 10.0, 0.0, &mut z, tol, &back, |t, y| {
            worst_back = worst_back.max((y[0] - t.cos()).abs());
        })
        .unwrap();
        assert!(worst_back < 1e-6, "backwards {worst_back:e}");
    }

    #[test]
    fn exponential_backwards() {
        let mut y = [1.0];
        integrate(
            |_, y, d| d[0] = y[0],
            0.0,
            -3.0,
            &mut y,
            Tolerance::default(),
        )
        .unwrap();
        assert!((y[0] - (-3f64).exp()).abs() < 1e-10);
    }
}
