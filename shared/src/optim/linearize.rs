//! Linearization of all shooting segments about an iterate, in parallel.

use super::transcription::Iterate;
use crate::integrate::segment::{linearize_stagewise, propagate, stage_width, Segment, SegmentMap};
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

/// Columns of segment `k`'s map (in [`SegmentMap`]'s layout: start state,
/// first knot, second knot, dilation) that the subproblem can use: controls
/// fixed at zero at a knot and a pinned dilation never move, so their
/// derivatives need not be carried (on the booster the aero segments need 16
/// of the 22 columns).
fn live_columns<M: Model>(model: &M, k: usize, nodes: usize) -> Vec<usize> {
    let d = model.dims();
    let mut cols: Vec<usize> = (0..d.nx).collect();
    for (knot, node) in [k, k + 1].into_iter().enumerate() {
        cols.extend(
            (0..d.nu)
                .filter(|&j| model.control_active(j, node, nodes))
                .map(|j| d.nx + knot * d.nu + j),
        );
    }
    let (lo, hi) = match segment_phase(k, nodes) {
        Phase::Aero => model.dilation_bounds()[0],
        Phase::Powered => model.dilation_bounds()[1],
    };
    if lo != hi {
        cols.push(d.nx + 2 * d.nu);
    }
    cols
}

macro_rules! dispatch {
    ($nd:expr, $model:expr, $seg:expr, $cols:expr, [$($n:literal),*]) => {
        match $nd {
            $($n => linearize_stagewise::<_, $n>($model, $seg, $cols),)*
            other => panic!("no dual width {other} compiled in; add it to optim::linearize"),
        }
    };
}

/// One segment's map with Jacobian (zero in the columns of controls fixed at
/// zero and of a pinned dilation).
pub fn linearize_segment<M: Model>(model: &M, it: &Iterate, k: usize, steps: usize) -> SegmentMap {
    let seg = segment(it, k, steps);
    let cols = live_columns(model, k, it.nodes());
    let d = model.dims();
    dispatch!(
        stage_width(d.nx, d.nu, &cols),
        model,
        &seg,
        &cols,
        [
            1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24,
            25, 26, 27, 28, 29, 30, 31, 32
        ]
    )
}

/// Whether `linearize_segment` supports the model's size.
pub fn supported<M: Model>(model: &M) -> bool {
    let d = model.dims();
    (1..=32).contains(&(d.nx + d.nu))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::booster::Booster;
    use crate::integrate::segment::linearize;
    use crate::lander::Lander;
    use crate::optim::guess;

    /// The pruned Jacobian equals the full-width one in every live column and
    /// the end state is identical; the dead columns are exactly the
    /// inactive controls (and the pinned dilation).
    fn check<M: Model, const FULL: usize>(model: &M, it: &Iterate) {
        let nodes = it.nodes();
        for k in 0..nodes - 1 {
            let pruned = linearize_segment(model, it, k, 4);
            let full = linearize::<M, FULL>(model, &segment(it, k, 4));
            assert_eq!(pruned.cols, full.cols);
            assert_eq!(pruned.end, full.end);
            let live = live_columns(model, k, nodes);
            for r in 0..pruned.end.len() {
                for c in 0..full.cols {
                    let (a, b) = (pruned.jac[r * FULL + c], full.jac[r * FULL + c]);
                    if live.contains(&c) {
                        assert!(
                            (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                            "seg {k} ({r},{c})"
                        );
                    } else {
                        assert_eq!(a, 0.0);
                    }
                }
            }
        }
    }

    #[test]
    fn pruned_jacobians_match_full_width_on_live_columns() {
        let booster = Booster::kerbin_reference();
        let mut it = guess::zero_control(&booster, 9, [40.0, 40.0], 4);
        for (k, u) in it.u.iter_mut().enumerate() {
            if k >= 4 {
                u[2] = 0.6;
                u[0] = 0.02;
            }
            u[3] = 0.1;
            u[4] = -0.05;
        }
        check::<_, 22>(&booster, &it);
        assert_eq!(live_columns(&booster, 0, 9).len(), 16);
        let lander = Lander::example();
        let mut it = guess::zero_control(&lander, 9, [40.0, 40.0], 4);
        for u in it.u.iter_mut() {
            u[2] = 1.0;
            u[5] = 2.0e4;
        }
        check::<_, 20>(&lander, &it);
        // Pinned dilations: no dilation column.
        assert_eq!(live_columns(&lander, 0, 9).len(), 7 + 3 + 3);
    }
}
