//! The trajectory panel: path views and the constrained quantities of one or
//! more solved trajectories against their limits.

use std::ops::Range;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::axis::{tick_label, Extent};
use super::geometry::{clip_ray, Plane};
use super::render::{write_png, DrawResult, Figure};
use super::theme::{
    draw_hline, draw_mesh, draw_polyline, draw_title, draw_vline, legend_and_body, line_style,
    linear_chart, series_color, Swatch, GUIDE_COLOR, LIMIT_COLOR,
};
use super::PlotError;

/// One solved trajectory, sampled at the times `t_s`.
///
/// Every per-sample vector is either empty (the quantity is not available
/// for this model) or exactly as long as `t_s`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrajectorySeries {
    /// Legend label, e.g. "min-fuel".
    pub name: String,
    pub t_s: Vec<f64>,
    /// Position in m: x north, y west (= z cross x), z up; the pad is the origin.
    pub position_m: Vec<[f64; 3]>,
    pub speed_m_s: Vec<f64>,
    /// Total angle of attack.
    pub alpha_deg: Vec<f64>,
    /// Dynamic pressure.
    pub q_pa: Vec<f64>,
    pub q_alpha_pa_deg: Vec<f64>,
    /// Throttle |u_T| (normalized thrust magnitude).
    pub throttle: Vec<f64>,
    /// Normalized fin commands [u1, u2].
    pub fins: Vec<[f64; 2]>,
    /// No-stall limits per sample: [[lower1, upper1], [lower2, upper2]], signed.
    pub fin_limits: Vec<[[f64; 2]; 2]>,
    /// Angular-rate magnitude.
    pub omega_deg_s: Vec<f64>,
    /// Sample at which the engine relights; marked in every panel.
    pub ignition_index: Option<usize>,
}

/// Path-constraint limits drawn as dashed lines; a non-finite value draws
/// no line (the constraint is off).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathLimits {
    pub alpha_max_deg: f64,
    pub q_max_pa: f64,
    pub q_alpha_max_pa_deg: f64,
    pub throttle_min: f64,
    pub throttle_max: f64,
    pub omega_max_deg_s: f64,
    /// Half-angle of the glideslope cone from the vertical:
    /// |r_xy| <= tan(glideslope_deg) r_z.
    pub glideslope_deg: f64,
}

impl TrajectorySeries {
    fn validate(&self, i: usize) -> Result<(), PlotError> {
        let n = self.t_s.len();
        let lengths = [
            ("position_m", self.position_m.len()),
            ("speed_m_s", self.speed_m_s.len()),
            ("alpha_deg", self.alpha_deg.len()),
            ("q_pa", self.q_pa.len()),
            ("q_alpha_pa_deg", self.q_alpha_pa_deg.len()),
            ("throttle", self.throttle.len()),
            ("fins", self.fins.len()),
            ("fin_limits", self.fin_limits.len()),
            ("omega_deg_s", self.omega_deg_s.len()),
        ];
        for (field, len) in lengths {
            if len != 0 && len != n {
                return Err(PlotError::invalid(
                    format!("series[{i}].{field}"),
                    format!("{len} samples"),
                    format!("must be empty or as long as t_s ({n} samples)"),
                ));
            }
        }
        if let Some(k) = self.ignition_index {
            if k >= n {
                return Err(PlotError::invalid(
                    format!("series[{i}].ignition_index"),
                    k,
                    format!("must index one of the {n} samples"),
                ));
            }
        }
        Ok(())
    }

    fn label(&self, i: usize) -> String {
        if self.name.trim().is_empty() {
            format!("series {}", i + 1)
        } else {
            self.name.clone()
        }
    }

    fn ignition_time(&self) -> Option<f64> {
        self.ignition_index.and_then(|k| self.t_s.get(k).copied())
    }

    fn ignition_position(&self) -> Option<[f64; 3]> {
        self.ignition_index
            .and_then(|k| self.position_m.get(k).copied())
    }
}

/// Writes the trajectory figure of the paper ("Initialization min-time
/// trajectory"): north-up, west-up and top views of the path with the
/// glideslope cone and the ignition point, then altitude, speed, angle of
/// attack, dynamic pressure, q-alpha, throttle, both fin commands with their
/// no-stall limits, and angular rate against time, each with its limit.
/// Several series (e.g. min-fuel and min-time) overlay, with a shared legend.
pub fn trajectory_panel(
    path: &Path,
    series: &[TrajectorySeries],
    limits: &PathLimits,
) -> Result<(), PlotError> {
    for (i, s) in series.iter().enumerate() {
        s.validate(i)?;
    }
    write_png(path, &TrajectoryFigure { series, limits })
}

pub(crate) struct TrajectoryFigure<'a> {
    pub(crate) series: &'a [TrajectorySeries],
    pub(crate) limits: &'a PathLimits,
}

/// A curve of one time panel, already in display units.
struct Curve {
    points: Vec<(f64, f64)>,
    color: RGBColor,
    dashed: bool,
}

struct TimePanel {
    caption: &'static str,
    y_desc: &'static str,
    curves: Vec<Curve>,
    limits: Vec<f64>,
}

impl TrajectoryFigure<'_> {
    /// One solid curve per series: `value(series, sample)` against time.
    fn series_curves(&self, value: impl Fn(&TrajectorySeries, usize) -> f64) -> Vec<Curve> {
        self.series
            .iter()
            .enumerate()
            .map(|(i, s)| Curve {
                points: (0..s.t_s.len()).map(|k| (s.t_s[k], value(s, k))).collect(),
                color: series_color(i),
                dashed: false,
            })
            .collect()
    }

    fn scalar_panel(
        &self,
        caption: &'static str,
        y_desc: &'static str,
        values: fn(&TrajectorySeries) -> &[f64],
        scale: f64,
        limits: &[f64],
    ) -> TimePanel {
        TimePanel {
            caption,
            y_desc,
            curves: self.series_curves(|s, k| values(s).get(k).map_or(f64::NAN, |v| v * scale)),
            limits: limits.iter().map(|l| l * scale).collect(),
        }
    }

    fn altitude_panel(&self) -> TimePanel {
        TimePanel {
            caption: "altitude",
            y_desc: "up z (m)",
            curves: self.series_curves(|s, k| s.position_m.get(k).map_or(f64::NAN, |p| p[2])),
            limits: Vec::new(),
        }
    }

    fn fin_panel(&self, axis: usize) -> TimePanel {
        let mut curves = Vec::new();
        for (i, s) in self.series.iter().enumerate() {
            let color = series_color(i);
            curves.push(Curve {
                points: s
                    .t_s
                    .iter()
                    .zip(&s.fins)
                    .map(|(&t, u)| (t, u[axis]))
                    .collect(),
                color,
                dashed: false,
            });
            for bound in 0..2 {
                curves.push(Curve {
                    points: s
                        .t_s
                        .iter()
                        .zip(&s.fin_limits)
                        .map(|(&t, l)| (t, l[axis][bound]))
                        .collect(),
                    color,
                    dashed: true,
                });
            }
        }
        TimePanel {
            caption: if axis == 0 {
                "fin command u1"
            } else {
                "fin command u2"
            },
            y_desc: if axis == 0 { "u1 (–)" } else { "u2 (–)" },
            curves,
            limits: Vec::new(),
        }
    }

    fn time_range(&self) -> Range<f64> {
        let mut t = Extent::default();
        for s in self.series {
            t.include_all(s.t_s.iter().copied());
        }
        t.padded(0.02)
    }

    fn draw_time_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        panel: &TimePanel,
        t_range: Range<f64>,
    ) -> DrawResult<(), DB> {
        let mut y = Extent::default();
        for c in &panel.curves {
            y.include_all(c.points.iter().map(|p| p.1));
        }
        y.include_all(panel.limits.iter().copied());
        let mut chart = linear_chart(area, panel.caption, t_range, y.padded(0.06))?;
        draw_mesh(&mut chart, "t (s)", panel.y_desc, &tick_label)?;
        for (i, s) in self.series.iter().enumerate() {
            if let Some(t) = s.ignition_time() {
                draw_vline(
                    &mut chart,
                    t,
                    series_color(i).mix(0.6).stroke_width(1),
                    false,
                )?;
            }
        }
        for &l in &panel.limits {
            draw_hline(&mut chart, l, line_style(LIMIT_COLOR))?;
        }
        for c in &panel.curves {
            let style = if c.dashed {
                c.color.stroke_width(2)
            } else {
                line_style(c.color)
            };
            draw_polyline(&mut chart, c.points.iter().copied(), style, c.dashed)?;
        }
        Ok(())
    }

    fn draw_path_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        plane: Plane,
        caption: &str,
    ) -> DrawResult<(), DB> {
        let mut h = Extent::default();
        let mut v = Extent::default();
        h.include(0.0);
        v.include(0.0);
        for s in self.series {
            for p in &s.position_m {
                let (a, b) = plane.project(p);
                if a.is_finite() && b.is_finite() {
                    h.include(a);
                    v.include(b);
                }
            }
        }
        let (hr, vr) = (h.padded(0.05), v.padded(0.05));
        let mut chart = linear_chart(area, caption, hr.clone(), vr.clone())?;
        let (h_desc, v_desc) = plane.labels();
        draw_mesh(&mut chart, h_desc, v_desc, &tick_label)?;
        let g = self.limits.glideslope_deg.to_radians().tan();
        if plane != Plane::NorthEast && g.is_finite() && g >= 0.0 {
            for side in [-1.0, 1.0] {
                if let Some(seg) = clip_ray(
                    (0.0, 0.0),
                    (side * g, 1.0),
                    (hr.start, hr.end),
                    (vr.start, vr.end),
                ) {
                    // Shade the side of the cone the glideslope forbids.
                    let far = if side > 0.0 { hr.end } else { hr.start };
                    chart.draw_series(std::iter::once(Polygon::new(
                        vec![
                            seg[0],
                            seg[1],
                            (far, seg[1].1),
                            (far, vr.start),
                            (0.0, vr.start),
                        ],
                        GUIDE_COLOR.mix(0.15).filled(),
                    )))?;
                    draw_polyline(&mut chart, seg, line_style(GUIDE_COLOR), true)?;
                }
            }
        }
        chart.draw_series(std::iter::once(TriangleMarker::new(
            (0.0, 0.0),
            9,
            BLACK.filled(),
        )))?;
        for (i, s) in self.series.iter().enumerate() {
            let points = s.position_m.iter().map(|p| plane.project(p));
            draw_polyline(&mut chart, points, line_style(series_color(i)), false)?;
        }
        for (i, s) in self.series.iter().enumerate() {
            if let Some(p) = s.ignition_position() {
                let (a, b) = plane.project(&p);
                if a.is_finite() && b.is_finite() {
                    chart.draw_series([
                        Circle::new((a, b), 8, series_color(i).filled()),
                        Circle::new((a, b), 8, BLACK.stroke_width(2)),
                    ])?;
                }
            }
        }
        Ok(())
    }

    fn legend(&self) -> Vec<(Swatch, String)> {
        let mut entries: Vec<(Swatch, String)> = self
            .series
            .iter()
            .enumerate()
            .map(|(i, s)| (Swatch::Line(series_color(i)), s.label(i)))
            .collect();
        entries.push((Swatch::Dashed(LIMIT_COLOR), "limit".to_owned()));
        entries.push((
            Swatch::Dashed(series_color(0)),
            "fin no-stall limits".to_owned(),
        ));
        entries.push((
            Swatch::Dashed(GUIDE_COLOR),
            format!(
                "glideslope cone {:.0}° from vertical (shaded: outside)",
                self.limits.glideslope_deg
            ),
        ));
        entries.push((
            Swatch::Marker(RGBColor(200, 200, 200)),
            "ignition (thin line: time)".to_owned(),
        ));
        entries.push((Swatch::Marker(BLACK), "pad".to_owned()));
        entries
    }
}

impl Figure for TrajectoryFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1800, 1200)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<(), DB> {
        draw_title(root, "Trajectory")?;
        let body = legend_and_body(root, &self.legend())?;
        let cells = body.split_evenly((3, 4));
        self.draw_path_panel(&cells[0], Plane::NorthUp, "path, north-up plane")?;
        self.draw_path_panel(&cells[1], Plane::EastUp, "path, west-up plane")?;
        self.draw_path_panel(&cells[2], Plane::NorthEast, "path, top view")?;
        let l = self.limits;
        let panels = [
            self.altitude_panel(),
            self.scalar_panel("speed", "|v| (m/s)", |s| &s.speed_m_s, 1.0, &[]),
            self.scalar_panel(
                "angle of attack",
                "α (deg)",
                |s| &s.alpha_deg,
                1.0,
                &[l.alpha_max_deg],
            ),
            self.scalar_panel(
                "dynamic pressure",
                "q (kPa)",
                |s| &s.q_pa,
                1e-3,
                &[l.q_max_pa],
            ),
            self.scalar_panel(
                "q-alpha",
                "qα (kPa·deg)",
                |s| &s.q_alpha_pa_deg,
                1e-3,
                &[l.q_alpha_max_pa_deg],
            ),
            self.scalar_panel(
                "throttle",
                "|u_T| (–)",
                |s| &s.throttle,
                1.0,
                &[l.throttle_min, l.throttle_max],
            ),
            self.fin_panel(0),
            self.fin_panel(1),
            self.scalar_panel(
                "angular rate",
                "|ω| (deg/s)",
                |s| &s.omega_deg_s,
                1.0,
                &[l.omega_max_deg_s],
            ),
        ];
        let t_range = self.time_range();
        for (cell, panel) in cells[3..].iter().zip(&panels) {
            self.draw_time_panel(cell, panel, t_range.clone())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::test_support::{render, sample_limits, sample_series};

    fn figure_pixels(
        series: &[TrajectorySeries],
        limits: &PathLimits,
    ) -> crate::plots::test_support::Pixels {
        render(&TrajectoryFigure { series, limits })
    }

    #[test]
    fn mismatched_lengths_name_the_field() {
        let good = sample_series("a", 1.0);
        let mut bad = sample_series("b", 1.0);
        bad.q_pa.truncate(3);
        let path = std::env::temp_dir().join("never-written.png");
        let err = trajectory_panel(&path, &[good, bad], &sample_limits()).unwrap_err();
        match err {
            PlotError::InvalidInput {
                field,
                value,
                reason,
            } => {
                assert_eq!(field, "series[1].q_pa");
                assert_eq!(value, "3 samples");
                assert!(reason.contains("81"), "{reason}");
            }
            other => panic!("unexpected error {other}"),
        }
        assert!(!path.exists());
    }

    #[test]
    fn ignition_index_must_be_a_sample() {
        let mut s = sample_series("a", 1.0);
        s.ignition_index = Some(81);
        let err = s.validate(0).unwrap_err();
        assert!(
            matches!(&err, PlotError::InvalidInput { field, .. } if field == "series[0].ignition_index"),
            "{err}"
        );
        s.ignition_index = Some(80);
        s.validate(0).unwrap();
        // Absent quantities are allowed.
        s.fins.clear();
        s.fin_limits.clear();
        s.validate(0).unwrap();
    }

    #[test]
    fn each_series_is_drawn_in_its_own_colour() {
        let series = [
            sample_series("min-fuel", 1.0),
            sample_series("min-time", 0.8),
        ];
        let px = figure_pixels(&series, &sample_limits());
        assert!(
            px.count(series_color(0)) > 3000,
            "{}",
            px.count(series_color(0))
        );
        assert!(
            px.count(series_color(1)) > 3000,
            "{}",
            px.count(series_color(1))
        );
        assert_eq!(px.count(series_color(2)), 0, "only two series were given");
        assert!(px.ink() > 0.05, "ink {}", px.ink());
    }

    #[test]
    fn limits_and_glideslope_are_drawn_only_when_finite() {
        let series = [sample_series("min-fuel", 1.0)];
        let on = figure_pixels(&series, &sample_limits());
        let off_limits = PathLimits {
            alpha_max_deg: f64::NAN,
            q_max_pa: f64::NAN,
            q_alpha_max_pa_deg: f64::INFINITY,
            throttle_min: f64::NAN,
            throttle_max: f64::NAN,
            omega_max_deg_s: f64::NAN,
            glideslope_deg: f64::NAN,
        };
        let off = figure_pixels(&series, &off_limits);
        // Seven dashed limit lines of ~250 px, 2 px wide, 10 on / 6 off.
        let black_gain = on.count(LIMIT_COLOR) as i64 - off.count(LIMIT_COLOR) as i64;
        assert!(
            black_gain > 1500,
            "limit lines add {black_gain} black pixels"
        );
        // Two glideslope rays in two panels; only the legend swatch remains.
        let guide_gain = on.count(GUIDE_COLOR) as i64 - off.count(GUIDE_COLOR) as i64;
        assert!(guide_gain > 300, "glideslope adds {guide_gain} pixels");
    }

    #[test]
    fn ignition_point_is_marked() {
        let with = [sample_series("a", 1.0)];
        let mut without = with.clone();
        without[0].ignition_index = None;
        let limits = sample_limits();
        let gain = figure_pixels(&with, &limits).count(series_color(0)) as i64
            - figure_pixels(&without, &limits).count(series_color(0)) as i64;
        // Three discs of radius 8 inside a 2 px black outline, ~110 px each.
        assert!(gain > 200, "markers add {gain} pixels");
    }

    #[test]
    fn non_finite_samples_are_skipped() {
        let mut s = sample_series("a", 1.0);
        for k in [0, 10, 11, 40, 80] {
            s.speed_m_s[k] = f64::NAN;
            s.q_pa[k] = f64::INFINITY;
            s.position_m[k][1] = f64::NEG_INFINITY;
            s.t_s[k + usize::from(k < 80)] = f64::NAN;
        }
        let all_nan = TrajectorySeries {
            name: "broken".to_owned(),
            t_s: vec![f64::NAN; 5],
            speed_m_s: vec![f64::NAN; 5],
            ignition_index: Some(2),
            ..Default::default()
        };
        let series = [s, all_nan];
        let px = figure_pixels(&series, &sample_limits());
        assert!(px.count(series_color(0)) > 3000);
    }
}
