//! Re-integration of a control history from the initial state with the
//! adaptive integrator: what verification and `ignition simulate` trust.

use super::dopri::{integrate, IntegrationError, Tolerance};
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
/// the controls' slopes jump.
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
    for k in 0..nodes - 1 {
        let phase = segment_phase(k, nodes);
        let sigma = match phase {
            Phase::Aero => controls.tau_a,
            Phase::Powered => controls.tau_p,
        };
        let (u0, u1) = (&controls.u[k], &controls.u[k + 1]);
        for s in 0..samples_per_segment {
            let l0 = s as f64 / samples_per_segment as f64;
            let l1 = (s + 1) as f64 / samples_per_segment as f64;
            // Integrate in lambda in [0, 1] across the segment, physical time
            // t = t_k + sigma * dtau * lambda.
            integrate(
                |lam, y, dy| {
                    for j in 0..d.nu {
                        u[j] = u0[j] * (1.0 - lam) + u1[j] * lam;
                    }
                    model.rates(y, &u, phase, dy, &mut ctcs);
                    for v in dy.iter_mut() {
                        *v *= sigma * dtau;
                    }
                },
                l0,
                l1,
                &mut x,
                tol,
            )?;
            if x.iter().any(|v| !v.is_finite()) {
                return Err(IntegrationError::NonFinite { t });
            }
            let lam = l1;
            let tau = (k as f64 + lam) * dtau;
            let uu: Vec<f64> = (0..d.nu)
                .map(|j| u0[j] * (1.0 - lam) + u1[j] * lam)
                .collect();
            out.push(Sample {
                tau,
                t: t + sigma * dtau * lam,
                x: x.clone(),
                u: uu,
                phase,
            });
        }
        t += sigma * dtau;
    }
    Ok(out)
}
