//! A synthetic reachable set for measuring the hull and the samplers without
//! solving trajectories: a rotated ellipsoid of booster size whose "solver"
//! answers an expansion the way the SCP does, at a local maximum: the exact
//! answer (the ray's exit point, the support point) pulled towards the
//! centre by a random factor in `[1 - shortfall, 1]`, and a small share of
//! subproblems rejected. Seeded and deterministic.
//!
//! Used by the sampler-cost bench, the workers bench (simulated booster
//! results through the real protocol) and the tests that check incremental
//! bookkeeping against a full recomputation on realistic point streams.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::hull::Point;
use super::sampler::Expansion;
use crate::scalar::{dot, sub};

/// What the synthetic solver returned for one expansion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SyntheticAnswer {
    /// An accepted point; `support_value` is `direction · point` for a
    /// support subproblem, `support_normal` the ellipsoid's outward normal
    /// at a ray's exit point (what the SCP's multipliers give).
    Accepted {
        point: Point,
        support_value: Option<f64>,
        support_normal: Option<Point>,
    },
    Rejected,
}

/// The ellipsoid and its answer model.
#[derive(Debug, Clone)]
pub struct SyntheticSet {
    center: Point,
    /// Rows: the ellipsoid's axes (orthonormal).
    axes: [Point; 3],
    semi_axes: Point,
    /// Largest fraction by which an answer falls short of the exact one.
    shortfall: f64,
    /// Share of subproblems rejected.
    reject_rate: f64,
    rng: ChaCha8Rng,
}

impl SyntheticSet {
    /// Booster-sized: semi-axes 900 x 600 x 400 m about the reference
    /// ignition point, tilted, answers up to 3% short, 0.4% rejected (the
    /// reference booster's rate).
    pub fn booster_like(seed: u64) -> Self {
        let (a, b) = (0.5f64, 0.3f64);
        let axes = [
            [a.cos() * b.cos(), a.sin() * b.cos(), b.sin()],
            [-a.sin(), a.cos(), 0.0],
            [-a.cos() * b.sin(), -a.sin() * b.sin(), b.cos()],
        ];
        SyntheticSet {
            center: [300.0, -670.0, 3800.0],
            axes,
            semi_axes: [900.0, 600.0, 400.0],
            shortfall: 0.03,
            reject_rate: 0.004,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The answer to the initial solve: a point inside the set.
    pub fn initial_point(&self) -> Point {
        self.center
    }

    /// The solver's answer to `expansion`.
    pub fn answer(&mut self, expansion: &Expansion) -> SyntheticAnswer {
        if self.rng.random::<f64>() < self.reject_rate {
            return SyntheticAnswer::Rejected;
        }
        let pull = 1.0 - self.shortfall * self.rng.random::<f64>();
        match expansion {
            Expansion::Ray {
                origin, direction, ..
            } => {
                // Exit point of the ray from the origin (inside the set), then
                // pulled back towards the origin: the ray's progress falls
                // short, never below the origin.
                let t = self.exit_distance(*origin, *direction);
                let point = [0, 1, 2].map(|k| origin[k] + pull * t * direction[k]);
                let exit = [0, 1, 2].map(|k| origin[k] + t * direction[k]);
                SyntheticAnswer::Accepted {
                    point,
                    support_value: None,
                    support_normal: self.normal_at(exit),
                }
            }
            Expansion::Support { direction, .. } => {
                let exact = self.support_point(*direction);
                let point = [0, 1, 2].map(|k| self.center[k] + pull * (exact[k] - self.center[k]));
                SyntheticAnswer::Accepted {
                    point,
                    support_value: Some(dot(*direction, point)),
                    support_normal: None,
                }
            }
        }
    }

    /// Coordinates in the ellipsoid's frame, scaled to the unit ball.
    fn to_unit(&self, v: Point) -> Point {
        [0, 1, 2].map(|k| dot(self.axes[k], v) / self.semi_axes[k])
    }

    /// Outward unit normal of the ellipsoid's level surface through `x`:
    /// the gradient of |M^-1 (x - c)|^2.
    fn normal_at(&self, x: Point) -> Option<Point> {
        let u = self.to_unit(sub(x, self.center));
        let mut g = [0.0; 3];
        for ((uk, semi), axis) in u.iter().zip(self.semi_axes).zip(self.axes) {
            for (gj, aj) in g.iter_mut().zip(axis) {
                *gj += uk / semi * aj;
            }
        }
        let length = dot(g, g).sqrt();
        (length > 0.0 && length.is_finite()).then(|| g.map(|c| c / length))
    }

    fn exit_distance(&self, origin: Point, direction: Point) -> f64 {
        let o = self.to_unit(sub(origin, self.center));
        let d = self.to_unit(direction);
        // |o + t d| = 1, largest root; an origin outside (rounding) gives 0.
        let (a, b, c) = (dot(d, d), 2.0 * dot(o, d), dot(o, o) - 1.0);
        let disc = b * b - 4.0 * a * c;
        if disc <= 0.0 {
            return 0.0;
        }
        ((-b + disc.sqrt()) / (2.0 * a)).max(0.0)
    }

    fn support_point(&self, direction: Point) -> Point {
        // x = c + M^2 d / sqrt(d' M^2 d), M = axes' diag(semi) axes.
        let local = [0, 1, 2].map(|k| dot(self.axes[k], direction) * self.semi_axes[k]);
        let scale = dot(local, local).sqrt();
        let mut x = self.center;
        for ((l, semi), axis) in local.iter().zip(self.semi_axes).zip(self.axes) {
            let w = l * semi / scale;
            for (xj, aj) in x.iter_mut().zip(axis) {
                *xj += w * aj;
            }
        }
        x
    }

    /// Exact volume of the ellipsoid.
    pub fn volume(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.semi_axes.iter().product::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn support_point_is_on_the_surface_and_maximizes_the_direction() {
        let set = SyntheticSet::booster_like(1);
        let d = [0.6, -0.48, 0.64];
        let x = set.support_point(d);
        let u = set.to_unit(sub(x, set.center));
        assert!((dot(u, u) - 1.0).abs() < 1e-12);
        // Against a dense sample of the surface.
        let mut best = f64::NEG_INFINITY;
        for i in 0..200 {
            for j in 0..400 {
                let (th, ph) = (
                    std::f64::consts::PI * i as f64 / 199.0,
                    std::f64::consts::TAU * j as f64 / 400.0,
                );
                let local = [th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()];
                let mut y = set.center;
                for ((l, semi), axis) in local.iter().zip(set.semi_axes).zip(set.axes) {
                    for (ym, am) in y.iter_mut().zip(axis) {
                        *ym += l * semi * am;
                    }
                }
                best = best.max(dot(d, y));
            }
        }
        assert!(dot(d, x) >= best - 1e-9 && dot(d, x) - best < 1.0);
    }

    /// The normal at a surface point is the direction whose support point
    /// it is.
    #[test]
    fn the_normal_at_a_support_point_is_its_direction() {
        let set = SyntheticSet::booster_like(1);
        let d = [0.6, -0.48, 0.64];
        let n = set.normal_at(set.support_point(d)).unwrap();
        assert!(dot(n, d) > 1.0 - 1e-12, "{n:?}");
    }

    #[test]
    fn exit_point_is_on_the_surface() {
        let set = SyntheticSet::booster_like(1);
        let o = [350.0, -600.0, 3790.0];
        let d = [0.0, 0.6, 0.8];
        let t = set.exit_distance(o, d);
        let x = [0, 1, 2].map(|k| o[k] + t * d[k]);
        let u = set.to_unit(sub(x, set.center));
        assert!((dot(u, u) - 1.0).abs() < 1e-12);
        assert!(t > 0.0);
    }
}
