//! Planar geometry for the orthogonal views of 3-D data.

/// One of the three orthogonal views of the ignition-point space, named by
/// its (horizontal, vertical) axes. Positions are x north, y west (= z cross x), z up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Plane {
    NorthEast,
    NorthUp,
    EastUp,
}

impl Plane {
    pub(crate) const ALL: [Plane; 3] = [Plane::NorthEast, Plane::NorthUp, Plane::EastUp];

    fn axes(self) -> (usize, usize) {
        match self {
            Plane::NorthEast => (0, 1),
            Plane::NorthUp => (0, 2),
            Plane::EastUp => (1, 2),
        }
    }

    pub(crate) fn project(self, p: &[f64; 3]) -> (f64, f64) {
        let (h, v) = self.axes();
        (p[h], p[v])
    }

    pub(crate) fn title(self) -> &'static str {
        match self {
            Plane::NorthEast => "north-west plane (x-y)",
            Plane::NorthUp => "north-up plane (x-z)",
            Plane::EastUp => "west-up plane (y-z)",
        }
    }

    pub(crate) fn labels(self) -> (&'static str, &'static str) {
        const NAMES: [&str; 3] = ["north x (m)", "west y (m)", "up z (m)"];
        let (h, v) = self.axes();
        (NAMES[h], NAMES[v])
    }
}

fn cross(o: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
}

/// Convex hull of planar points (Andrew's monotone chain), counter-clockwise
/// without repeating the first vertex; collinear and non-finite points are
/// dropped. Fewer than three distinct points come back as they are.
pub(crate) fn convex_hull_2d(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * pts.len());
    for pass in [false, true] {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass {
            Box::new(pts.iter().rev())
        } else {
            Box::new(pts.iter())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        // The last point of each chain starts the other one.
        hull.pop();
    }
    hull
}

/// The part of the ray `origin + s * dir`, s >= 0, inside the box
/// `[x0, x1] x [y0, y1]`, as its end points; `None` if it misses the box.
pub(crate) fn clip_ray(
    origin: (f64, f64),
    dir: (f64, f64),
    x: (f64, f64),
    y: (f64, f64),
) -> Option<[(f64, f64); 2]> {
    // Liang-Barsky on the slab intervals.
    let (mut s0, mut s1) = (0.0_f64, f64::INFINITY);
    for (o, d, lo, hi) in [(origin.0, dir.0, x.0, x.1), (origin.1, dir.1, y.0, y.1)] {
        if d == 0.0 {
            if o < lo || o > hi {
                return None;
            }
        } else {
            let (a, b) = ((lo - o) / d, (hi - o) / d);
            s0 = s0.max(a.min(b));
            s1 = s1.min(a.max(b));
        }
    }
    (s0 <= s1 && s1.is_finite()).then(|| {
        let at = |s: f64| (origin.0 + s * dir.0, origin.1 + s * dir.1);
        [at(s0), at(s1)]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn inside_or_on(hull: &[(f64, f64)], p: (f64, f64)) -> bool {
        (0..hull.len()).all(|i| cross(hull[i], hull[(i + 1) % hull.len()], p) >= -1e-9)
    }

    #[test]
    fn hull_matches_brute_force_extreme_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let pts: Vec<(f64, f64)> = (0..300)
            .map(|_| (rng.random_range(-5.0..5.0), rng.random_range(-2.0..9.0)))
            .collect();
        let hull = convex_hull_2d(&pts);
        // Counter-clockwise: every turn is strictly left.
        for i in 0..hull.len() {
            let (a, b, c) = (
                hull[i],
                hull[(i + 1) % hull.len()],
                hull[(i + 2) % hull.len()],
            );
            assert!(cross(a, b, c) > 0.0);
        }
        for &p in &pts {
            assert!(inside_or_on(&hull, p), "{p:?} outside the hull");
        }
        // Brute force: a point is a hull vertex iff some direction among many
        // makes it the unique maximiser; compare the maximisers.
        for k in 0..720 {
            let a = k as f64 * std::f64::consts::PI / 360.0;
            let d = (a.cos(), a.sin());
            let dot = |p: &(f64, f64)| p.0 * d.0 + p.1 * d.1;
            let best = pts.iter().map(dot).fold(f64::NEG_INFINITY, f64::max);
            let hull_best = hull.iter().map(dot).fold(f64::NEG_INFINITY, f64::max);
            assert!((best - hull_best).abs() < 1e-12);
        }
    }

    #[test]
    fn hull_of_square_with_interior_collinear_and_nan_points() {
        let pts = [
            (0.0, 0.0),
            (1.0, 0.0),
            (0.5, 0.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.5, 0.5),
            (f64::NAN, 3.0),
            (0.0, 0.0),
        ];
        assert_eq!(
            convex_hull_2d(&pts),
            vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
        );
        assert_eq!(convex_hull_2d(&[(1.0, 2.0)]), vec![(1.0, 2.0)]);
        assert!(convex_hull_2d(&[]).is_empty());
    }

    #[test]
    fn ray_clipping() {
        // Glideslope-like ray from the pad, 60 deg from vertical.
        let t = 60f64.to_radians().tan();
        let seg = clip_ray((0.0, 0.0), (t, 1.0), (-1000.0, 1000.0), (0.0, 5000.0)).unwrap();
        assert_eq!(seg[0], (0.0, 0.0));
        assert!((seg[1].0 - 1000.0).abs() < 1e-9 && (seg[1].1 - 1000.0 / t).abs() < 1e-9);
        // Starting outside and pointing away misses.
        assert!(clip_ray((0.0, -1.0), (0.0, -1.0), (-1.0, 1.0), (0.0, 1.0)).is_none());
        // Starting outside and pointing in enters at the boundary.
        let seg = clip_ray((0.0, -1.0), (0.0, 1.0), (-1.0, 1.0), (0.0, 2.0)).unwrap();
        assert_eq!(seg, [(0.0, 0.0), (0.0, 2.0)]);
        let proj = Plane::EastUp.project(&[1.0, 2.0, 3.0]);
        assert_eq!(proj, (2.0, 3.0));
    }
}
