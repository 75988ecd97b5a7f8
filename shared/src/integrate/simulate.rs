//! Re-integration of a control history from the initial state with the
//! adaptive integrator: what verification and `ignition simulate` trust.

use super::dopri::{integrate_dense, IntegrationError, Tolerance};
use crate::model::{segment_phase, Model, Phase};

/// One output sample of a re-integrated trajectory.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Sample {
    pub tau: f64,
    pub t: f64,
    pub x: Vec<f64>,
    pub u: Vec<f64>,
    #[serde(skip)]
    pub phase: Phase,
}

/// Controls on the node grid and the two dilations.
#[derive(Debug, Clone)]
pub struct ControlHistory {
    /// nodes x nu, first-order hold between nodes.
    pub u: Vec<Vec<f64>>,
    pub tau_a: f64,
    pub tau_p: f64,
}

impl ControlHistory {
    pub fn nodes(&self) -> usize {
        self.u.len()
    }
}

/// Re-integrates from `x0` with `samples_per_segment` outputs per segment
/// (plus the initial point). The integrator restarts at every node, where
/// the controls' slopes jump; inside a segment its steps are the error
/// control's own, and the outputs between nodes come from the steps'
/// continuous extension (`dopri::integrate_dense`). The node states, and
/// so the landing, are the steps' own.
pub fn simulate<M: Model>(
    model: &M,
    x0: &[f64],
    controls: &ControlHistory,
    samples_per_segment: usize,
    tol: Tolerance,
) -> Result<Vec<Sample>, IntegrationError> {
    let d = model.dims();
    let nodes = controls.nodes();
    let dtau = 1.0 / (nodes - 1) as f64;
    let mut x = x0.to_vec();
    let mut out = Vec::with_capacity((nodes - 1) * samples_per_segment + 1);
    let mut t = 0.0;
    out.push(Sample {
        tau: 0.0,
        t,
        x: x.clone(),
        u: controls.u[0].clone(),
        phase: segment_phase(0, nodes),
    });
    let mut ctcs = vec![0.0; d.nc];
    let mut u = vec![0.0; d.nu];
    // Output points inside a segment, in its normalized time.
    let interior: Vec<f64> = (1..samples_per_segment)
        .map(|s| s as f64 / samples_per_segment as f64)
        .collect();
    for k in 0..nodes - 1 {
        let phase = segment_phase(k, nodes);
        let sigma = match phase {
            Phase::Aero => controls.tau_a,
            Phase::Powered => controls.tau_p,
        };
        let (u0, u1) = (&controls.u[k], &controls.u[k + 1]);
        // Integrate in lambda in [0, 1] across the segment, physical time
        // t = t_k + sigma * dtau * lambda; the outputs inside it come from
        // the steps' continuous extension, the node from the steps.
        let t_k = t;
        let sample = |lam: f64, x: &[f64]| Sample {
            tau: (k as f64 + lam) * dtau,
            t: t_k + sigma * dtau * lam,
            x: x.to_vec(),
            u: (0..d.nu)
                .map(|j| u0[j] * (1.0 - lam) + u1[j] * lam)
                .collect(),
            phase,
        };
        let first = out.len();
        integrate_dense(
            |lam, y, dy| {
                for j in 0..d.nu {
                    u[j] = u0[j] * (1.0 - lam) + u1[j] * lam;
                }
                model.rates(y, &u, phase, dy, &mut ctcs);
                for v in dy.iter_mut() {
                    *v *= sigma * dtau;
                }
            },
            0.0,
            1.0,
            &mut x,
            tol,
            &interior,
            |lam, y| out.push(sample(lam, y)),
        )?;
        if x.iter().any(|v| !v.is_finite())
            || out[first..]
                .iter()
                .any(|s| s.x.iter().any(|v| !v.is_finite()))
        {
            return Err(IntegrationError::NonFinite { t });
        }
        out.push(sample(1.0, &x));
        t += sigma * dtau;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::booster::Booster;
    use crate::integrate::dopri::integrate;

    /// The outputs between nodes, read from the steps' continuous
    /// extension at verification's tolerance, against a re-integration
    /// that ends a step at every output (the previous method) at a
    /// tolerance a thousand times tighter, on a booster flight with
    /// throttle and fins moving. Errors are per state, against the state's
    /// scale: at the nodes, where the steps are the error control's own,
    /// within 1e-6; between them, from the 4th-order interpolant, within
    /// 1e-5 (a verification reads path values against limits to 5%).
    #[test]
    fn outputs_between_nodes_match_a_tighter_reintegration() {
        let booster = Booster::kerbin_reference();
        let d = booster.dims();
        let nodes = 9;
        let u: Vec<Vec<f64>> = (0..nodes)
            .map(|k| {
                let mut u = vec![0.0; d.nu];
                if k >= nodes / 2 {
                    u[2] = 0.6 + 0.05 * k as f64;
                    u[0] = 0.02;
                }
                u[3] = 0.1 * (k as f64).sin();
                u[4] = -0.05;
                u
            })
            .collect();
        let controls = ControlHistory {
            u,
            tau_a: 40.0,
            tau_p: 40.0,
        };
        let x0 = booster.initial_state().to_vec();
        let tol = Tolerance {
            rtol: 1e-9,
            atol: 1e-9,
            max_steps: 200_000,
        };
        let samples = 20;
        let dense = simulate(&booster, &x0, &controls, samples, tol).unwrap();
        // The reference: one integration per output interval.
        let dtau = 1.0 / (nodes - 1) as f64;
        let mut x = x0.clone();
        let mut ctcs = vec![0.0; d.nc];
        let mut uu = vec![0.0; d.nu];
        let mut worst: f64 = 0.0;
        let scale = booster.state_scale();
        let reference_tol = Tolerance {
            rtol: 1e-12,
            atol: 1e-12,
            max_steps: 2_000_000,
        };
        for k in 0..nodes - 1 {
            let phase = segment_phase(k, nodes);
            let sigma = match phase {
                Phase::Aero => controls.tau_a,
                Phase::Powered => controls.tau_p,
            };
            let (u0, u1) = (&controls.u[k], &controls.u[k + 1]);
            for s in 0..samples {
                let (l0, l1) = (s as f64 / samples as f64, (s + 1) as f64 / samples as f64);
                integrate(
                    |lam, y, dy| {
                        for j in 0..d.nu {
                            uu[j] = u0[j] * (1.0 - lam) + u1[j] * lam;
                        }
                        booster.rates(y, &uu, phase, dy, &mut ctcs);
                        dy.iter_mut().for_each(|v| *v *= sigma * dtau);
                    },
                    l0,
                    l1,
                    &mut x,
                    reference_tol,
                )
                .unwrap();
                let out = &dense[k * samples + s + 1];
                assert!((out.tau - (k as f64 + l1) * dtau).abs() < 1e-12);
                let bound = if s + 1 == samples { 1e-6 } else { 1e-5 };
                for (i, (a, b)) in out.x.iter().zip(&x).enumerate() {
                    let err = (a - b).abs() / scale[i];
                    assert!(
                        err < bound,
                        "segment {k} output {s} state {i}: {a} against {b}"
                    );
                    worst = worst.max(err);
                }
            }
        }
        assert_eq!(dense.len(), (nodes - 1) * samples + 1);
        println!("largest error against the state scale: {worst:e}");
    }
}
