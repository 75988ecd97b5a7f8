//! Initial guesses.

use super::transcription::Iterate;
use crate::integrate::segment::{propagate, Segment};
use crate::model::{segment_phase, Model, Phase};

/// The zero-control trajectory propagated from the initial state with the
/// given dilations (the paper's initialization). Node states are the
/// shooting map's, so every dynamics defect is zero.
pub fn zero_control<M: Model>(
    model: &M,
    nodes: usize,
    dilation: [f64; 2],
    steps: usize,
) -> Iterate {
    let d = model.dims();
    let u = vec![vec![0.0; d.nu]; nodes];
    let mut x = vec![model.initial_state()];
    for k in 0..nodes - 1 {
        let phase = segment_phase(k, nodes);
        let seg = Segment {
            x: &x[k],
            u0: &u[k],
            u1: &u[k + 1],
            dilation: match phase {
                Phase::Aero => dilation[0],
                Phase::Powered => dilation[1],
            },
            phase,
            dtau: 1.0 / (nodes - 1) as f64,
            steps,
        };
        let end = propagate(model, &seg);
        x.push(end[..d.nx].to_vec());
    }
    Iterate { x, u, dilation }
}
