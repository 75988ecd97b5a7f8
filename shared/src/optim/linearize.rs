//! Linearization of all shooting segments about an iterate, in parallel.

use super::transcription::Iterate;
use crate::integrate::segment::{linearize, propagate, Segment, SegmentMap};
use crate::model::{segment_phase, Model, Phase};
use rayon::prelude::*;

fn segment<'a>(it: &'a Iterate, k: usize, steps: usize) -> Segment<'a> {
    let nodes = it.nodes();
    let phase = segment_phase(k, nodes);
    Segment {
        x: &it.x[k],
        u0: &it.u[k],
        u1: &it.u[k + 1],
        dilation: match phase {
            Phase::Aero => it.dilation[0],
            Phase::Powered => it.dilation[1],
        },
        phase,
        dtau: 1.0 / (nodes - 1) as f64,
        steps,
    }
}

macro_rules! dispatch {
    ($nd:expr, $model:expr, $seg:expr, [$($n:literal),*]) => {
        match $nd {
            $($n => linearize::<_, $n>($model, $seg),)*
            other => panic!("no dual width {other} compiled in; add it to optim::linearize"),
        }
    };
}

/// One segment's map with Jacobian.
pub fn linearize_segment<M: Model>(model: &M, it: &Iterate, k: usize, steps: usize) -> SegmentMap {
    let d = model.dims();
    let nd = d.nx + 2 * d.nu + 1;
    let seg = segment(it, k, steps);
    dispatch!(
        nd,
        model,
        &seg,
        [
            4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26,
            27, 28, 29, 30, 31, 32
        ]
    )
}

/// Whether `linearize_segment` supports the model's size.
pub fn supported<M: Model>(model: &M) -> bool {
    let d = model.dims();
    (4..=32).contains(&(d.nx + 2 * d.nu + 1))
}

/// All segments' maps with Jacobians (rayon).
pub fn linearize_all<M: Model>(model: &M, it: &Iterate, steps: usize) -> Vec<SegmentMap> {
    (0..it.nodes() - 1)
        .into_par_iter()
        .map(|k| linearize_segment(model, it, k, steps))
        .collect()
}

/// All segments' end states only (rayon).
pub fn propagate_all<M: Model>(model: &M, it: &Iterate, steps: usize) -> Vec<Vec<f64>> {
    (0..it.nodes() - 1)
        .into_par_iter()
        .map(|k| propagate(model, &segment(it, k, steps)))
        .collect()
}
