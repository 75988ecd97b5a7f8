//! Rendering figures into memory and reading back PNG headers, for tests.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use plotters::prelude::*;

use super::font;
use super::render::Figure;

/// An RGB pixel buffer of a rendered figure.
pub(crate) struct Pixels {
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) rgb: Vec<u8>,
}

impl Pixels {
    pub(crate) fn count(&self, color: RGBColor) -> usize {
        self.rgb
            .chunks_exact(3)
            .filter(|p| p[0] == color.0 && p[1] == color.1 && p[2] == color.2)
            .count()
    }

    /// Share of pixels that are not pure white.
    pub(crate) fn ink(&self) -> f64 {
        let inked = self
            .rgb
            .chunks_exact(3)
            .filter(|p| p.iter().any(|&c| c != 255))
            .count();
        inked as f64 / (self.width as f64 * self.height as f64)
    }

    /// Pixels of `color` inside the rows `y0..y1` and columns `x0..x1`.
    pub(crate) fn count_in(&self, color: RGBColor, x: (u32, u32), y: (u32, u32)) -> usize {
        let mut n = 0;
        for row in y.0..y.1.min(self.height) {
            for col in x.0..x.1.min(self.width) {
                let i = 3 * (row * self.width + col) as usize;
                if self.rgb[i..i + 3] == [color.0, color.1, color.2] {
                    n += 1;
                }
            }
        }
        n
    }
}

/// Draws `figure` on a white in-memory canvas, as `write_png` would.
pub(crate) fn render(figure: &impl Figure) -> Pixels {
    font::ensure_registered().unwrap();
    let (width, height) = figure.size();
    let mut rgb = vec![0u8; 3 * (width * height) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        root.fill(&WHITE).unwrap();
        figure.draw(&root).unwrap();
        root.present().unwrap();
    }
    Pixels { width, height, rgb }
}

/// A fresh PNG path in the system temp folder.
pub(crate) fn temp_png(stem: &str) -> PathBuf {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!(
        "ignition-plots-{}-{n}-{stem}.png",
        std::process::id()
    ))
}

/// Width and height from the PNG signature and IHDR chunk; panics if the
/// file is not a PNG.
pub(crate) fn png_header_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert!(
        bytes.len() > 33,
        "{} bytes is too short for a PNG",
        bytes.len()
    );
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

/// A plausible booster descent from (x, y, z) = (500, 2500, 15000) m to the
/// pad over 80 s, relighting at the middle sample; `k` varies the shape.
pub(crate) fn sample_series(name: &str, k: f64) -> super::TrajectorySeries {
    let n = 81;
    let total = 80.0;
    let mut s = super::TrajectorySeries {
        name: name.to_owned(),
        ignition_index: Some(n / 2),
        ..Default::default()
    };
    for i in 0..n {
        let t = total * i as f64 / (n - 1) as f64;
        let f = 1.0 - t / total;
        let z = 15000.0 * f.powf(1.3 * k);
        let speed = 20.0 + 430.0 * f.powf(0.8);
        let rho = 1.2 * (-z / 8000.0).exp();
        let q = 0.5 * rho * speed * speed;
        let alpha = 4.0 + 12.0 * (t / 13.0).sin().abs() * f;
        let bound = 0.55 + 0.35 * (t / 9.0).cos();
        s.t_s.push(t);
        s.position_m
            .push([500.0 * f.powi(2) * k, 2500.0 * f.powf(1.5), z]);
        s.speed_m_s.push(speed);
        s.alpha_deg.push(alpha);
        s.q_pa.push(q);
        s.q_alpha_pa_deg.push(q * alpha);
        s.throttle.push(if i < n / 2 {
            0.0
        } else {
            0.5 + 0.5 * f * k.min(1.0)
        });
        s.fins
            .push([bound * (t / 7.0).sin(), -bound * (t / 11.0).cos()]);
        s.fin_limits.push([[-bound, bound], [-0.9 * bound, bound]]);
        s.omega_deg_s.push(10.0 * (t / 5.0).sin().abs() * f);
    }
    s
}

pub(crate) fn sample_limits() -> super::PathLimits {
    super::PathLimits {
        alpha_max_deg: 25.0,
        q_max_pa: 80e3,
        q_alpha_max_pa_deg: 1e6,
        throttle_min: 0.5,
        throttle_max: 1.0,
        omega_max_deg_s: 15.0,
        glideslope_deg: 60.0,
    }
}

/// Reachability data around a real convex hull of seeded random ignition
/// points, with routes and histories of the shapes the sampler produces.
pub(crate) fn sample_reach() -> super::ReachPlotData {
    use ignition_shared::reach::hull::Hull;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let centre = [1800.0, 900.0, 3200.0];
    let semi = [1400.0, 900.0, 1100.0];
    let mut accepted = Vec::new();
    while accepted.len() < 400 {
        let u: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        if u.iter().map(|c| c * c).sum::<f64>() <= 1.0 {
            accepted.push(std::array::from_fn(|k| centre[k] + semi[k] * u[k]));
        }
    }
    let summary = Hull::from_points(&accepted).unwrap().summary();
    let extreme = |axis: usize, sign: f64| {
        *summary
            .vertices
            .iter()
            .max_by(|a, b| (sign * a[axis]).total_cmp(&(sign * b[axis])))
            .unwrap()
    };
    let path_through = |p: [f64; 3]| -> Vec<[f64; 3]> {
        let start = [500.0, 2500.0, 15000.0];
        (0..=40)
            .map(|i| {
                let s = i as f64 / 40.0;
                if s <= 0.5 {
                    std::array::from_fn(|k| start[k] + (p[k] - start[k]) * 2.0 * s)
                } else {
                    std::array::from_fn(|k| p[k] * (2.0 - 2.0 * s))
                }
            })
            .collect()
    };
    let names = ["max north", "min north", "max east", "max up"];
    let picks = [
        extreme(0, 1.0),
        extreme(0, -1.0),
        extreme(1, 1.0),
        extreme(2, 1.0),
    ];
    let extremal_paths = names
        .iter()
        .zip(picks)
        .map(|(n, p)| ((*n).to_owned(), path_through(p)))
        .collect();
    let routes = picks
        .iter()
        .map(|end| {
            (0..=4)
                .map(|j| {
                    let s = j as f64 / 4.0;
                    let wobble = if j % 4 == 0 { 0.0 } else { 150.0 };
                    std::array::from_fn(|k| centre[k] + (end[k] - centre[k]) * s + wobble)
                })
                .collect()
        })
        .collect();
    let volume_history = (1..=500)
        .map(|i| {
            let v = 4.0 / 3.0 * std::f64::consts::PI * semi.iter().product::<f64>();
            (i, 1.6 * i as f64, v * (1.0 - (-(i as f64) / 120.0).exp()))
        })
        .collect();
    let subproblem_times_s = (0..2000)
        .map(|_| {
            // Log-normal-like right tail around 1.6 s.
            let u: f64 = rng.random_range(0.0..1.0);
            let w: f64 = rng.random_range(0.0..1.0);
            1.2 + 0.5 * (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * w).cos().abs()
        })
        .collect();
    super::ReachPlotData {
        hull_vertices: summary.vertices,
        hull_faces: summary.faces,
        accepted_points: accepted,
        extremal_paths,
        routes,
        volume_history,
        subproblem_times_s,
    }
}
