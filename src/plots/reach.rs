//! Figures of the reachability analysis: the hull's orthogonal projections,
//! the expansion routes, volume growth and subproblem run times.

use std::collections::BTreeSet;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::axis::{integer_tick_label, tick_label, Extent};
use super::geometry::{convex_hull_2d, Plane};
use super::render::{write_png, DrawResult, Figure};
use super::theme::{
    draw_mesh, draw_polyline, draw_title, draw_vline, legend_and_body, line_legend, line_style,
    linear_chart, series_color, Chart, Swatch, HULL_COLOR, ORIGIN_COLOR,
};
use super::PlotError;

/// One entry of a volume history: (iteration, wall time in s, volume in m³).
pub type VolumeSample = (usize, f64, f64);

/// Everything the reachability figures show. Positions are in m, x north,
/// y west (= z cross x), z up, pad at the origin.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReachPlotData {
    pub hull_vertices: Vec<[f64; 3]>,
    /// Triangles as indices into `hull_vertices`.
    pub hull_faces: Vec<[usize; 3]>,
    /// Every accepted (certified) ignition point.
    pub accepted_points: Vec<[f64; 3]>,
    /// Trajectories through the most extreme hull vertices, as positions
    /// over time, with a legend label (e.g. "max north").
    pub extremal_paths: Vec<(String, Vec<[f64; 3]>)>,
    /// Chains of ignition points, initial origin first, each point the
    /// origin of the subproblem that produced the next; the last point is
    /// an extremal vertex.
    pub routes: Vec<Vec<[f64; 3]>>,
    pub volume_history: Vec<VolumeSample>,
    pub subproblem_times_s: Vec<f64>,
}

impl ReachPlotData {
    fn validate(&self) -> Result<(), PlotError> {
        let n = self.hull_vertices.len();
        for (f, face) in self.hull_faces.iter().enumerate() {
            for (k, &v) in face.iter().enumerate() {
                if v >= n {
                    return Err(PlotError::invalid(
                        format!("hull_faces[{f}][{k}]"),
                        v,
                        format!("must index one of the {n} hull vertices"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Writes the paper's "Reachable ignition polytope with extremal
/// trajectories": the hull projected on the north-east, north-up and
/// east-up planes (2-D hull of the projected vertices, shaded, with the
/// projected facet edges), every accepted ignition point, and the extremal
/// trajectories.
pub fn hull_projections(path: &Path, data: &ReachPlotData) -> Result<(), PlotError> {
    data.validate()?;
    write_png(path, &HullFigure { data })
}

/// Writes the paper's "Expansion trajectories for extremal points on the
/// polytope": on the same three projections, each route of successive
/// origins (arrows from an origin to the point its subproblem produced)
/// from the initial ignition point (red) to an extremal vertex.
pub fn expansion_routes(path: &Path, data: &ReachPlotData) -> Result<(), PlotError> {
    data.validate()?;
    write_png(path, &RoutesFigure { data })
}

/// Writes the paper's "Convergence history and wall clock time for the
/// reachability problem": hull volume against iteration and against wall
/// time.
pub fn volume_history(path: &Path, data: &ReachPlotData) -> Result<(), PlotError> {
    let runs = [("hull volume".to_owned(), data.volume_history.clone())];
    write_png(
        path,
        &VolumeFigure {
            title: "Reachable-set volume",
            runs: &runs,
        },
    )
}

/// Overlays the volume histories of several samplers (volume against
/// iteration and against wall time), to compare them with the paper's
/// random-direction sampler of the reachability convergence figure.
pub fn volume_comparison(
    path: &Path,
    runs: &[(String, Vec<VolumeSample>)],
) -> Result<(), PlotError> {
    write_png(
        path,
        &VolumeFigure {
            title: "Reachable-set volume by sampler",
            runs,
        },
    )
}

/// Writes the paper's "Subproblem running time distribution": a histogram
/// of subproblem wall times with the median and mean marked.
pub fn subproblem_histogram(path: &Path, data: &ReachPlotData) -> Result<(), PlotError> {
    write_png(
        path,
        &HistogramFigure {
            times_s: &data.subproblem_times_s,
        },
    )
}

const POINT_COLOR: RGBColor = RGBColor(70, 70, 70);

fn finite3(p: &[f64; 3]) -> bool {
    p.iter().all(|c| c.is_finite())
}

/// A projection panel with the hull drawn, its axes spanning `extra` too.
fn hull_panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    data: &ReachPlotData,
    plane: Plane,
    extra: &[&[[f64; 3]]],
    wireframe: bool,
) -> DrawResult<Chart<'a, DB>, DB> {
    let mut h = Extent::default();
    let mut v = Extent::default();
    let sets = std::iter::once(data.hull_vertices.as_slice()).chain(extra.iter().copied());
    for p in sets.flatten().filter(|p| finite3(p)) {
        let (a, b) = plane.project(p);
        h.include(a);
        v.include(b);
    }
    let mut chart = linear_chart(area, plane.title(), h.padded(0.05), v.padded(0.05))?;
    let (h_desc, v_desc) = plane.labels();
    draw_mesh(&mut chart, h_desc, v_desc, &tick_label)?;

    let projected: Vec<(f64, f64)> = data
        .hull_vertices
        .iter()
        .filter(|p| finite3(p))
        .map(|p| plane.project(p))
        .collect();
    let outline = convex_hull_2d(&projected);
    if outline.len() >= 3 {
        chart.draw_series(std::iter::once(Polygon::new(
            outline.clone(),
            HULL_COLOR.mix(0.22).filled(),
        )))?;
    }
    if wireframe {
        let mut edges = BTreeSet::new();
        for f in &data.hull_faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                edges.insert((a.min(b), a.max(b)));
            }
        }
        let style = HULL_COLOR.mix(0.35).stroke_width(1);
        chart.draw_series(edges.into_iter().filter_map(|(a, b)| {
            let (pa, pb) = (&data.hull_vertices[a], &data.hull_vertices[b]);
            (finite3(pa) && finite3(pb))
                .then(|| PathElement::new(vec![plane.project(pa), plane.project(pb)], style))
        }))?;
    }
    if outline.len() >= 2 {
        let mut closed = outline.clone();
        closed.push(outline[0]);
        draw_polyline(&mut chart, closed, line_style(HULL_COLOR), false)?;
    }
    Ok(chart)
}

struct HullFigure<'a> {
    data: &'a ReachPlotData,
}

impl Figure for HullFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1800, 760)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<(), DB> {
        let d = self.data;
        draw_title(
            root,
            "Reachable ignition set (estimate) with extremal trajectories",
        )?;
        let mut legend = vec![
            (Swatch::Fill(HULL_COLOR), "hull projection".to_owned()),
            (
                Swatch::Marker(POINT_COLOR),
                format!("accepted ignition points ({})", d.accepted_points.len()),
            ),
        ];
        for (i, (name, _)) in d.extremal_paths.iter().enumerate() {
            legend.push((Swatch::Line(series_color(i)), name.clone()));
        }
        let body = legend_and_body(root, &legend)?;
        let mut extra: Vec<&[[f64; 3]]> = vec![&d.accepted_points];
        extra.extend(d.extremal_paths.iter().map(|(_, p)| p.as_slice()));
        for (cell, plane) in body.split_evenly((1, 3)).iter().zip(Plane::ALL) {
            let mut chart = hull_panel(cell, d, plane, &extra, true)?;
            chart.draw_series(
                d.accepted_points
                    .iter()
                    .filter(|p| finite3(p))
                    .map(|p| Circle::new(plane.project(p), 2, POINT_COLOR.mix(0.7).filled())),
            )?;
            for (i, (_, positions)) in d.extremal_paths.iter().enumerate() {
                let points = positions.iter().map(|p| plane.project(p));
                draw_polyline(&mut chart, points, line_style(series_color(i)), false)?;
            }
        }
        Ok(())
    }
}

struct RoutesFigure<'a> {
    data: &'a ReachPlotData,
}

/// A filled arrowhead at `tip` pointing away from `tail`, sized in pixels
/// so it looks the same whatever the axis scales.
fn arrowhead<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    tail: (f64, f64),
    tip: (f64, f64),
    color: RGBColor,
) -> DrawResult<(), DB> {
    let (p0, p1) = (chart.backend_coord(&tail), chart.backend_coord(&tip));
    let (dx, dy) = ((p1.0 - p0.0) as f64, (p1.1 - p0.1) as f64);
    let len = dx.hypot(dy);
    if len < 4.0 {
        return Ok(());
    }
    let (ux, uy) = (dx / len, dy / len);
    let (length, half_width) = (14.0_f64.min(len), 6.0);
    let corner = |side: f64| {
        (
            (-ux * length - side * uy * half_width).round() as i32,
            (-uy * length + side * ux * half_width).round() as i32,
        )
    };
    chart.plotting_area().draw(
        &(EmptyElement::at(tip)
            + Polygon::new(vec![(0, 0), corner(1.0), corner(-1.0)], color.filled())),
    )
}

impl Figure for RoutesFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1800, 760)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<(), DB> {
        let d = self.data;
        draw_title(root, "Expansion routes to the extremal points")?;
        let mut legend = vec![
            (Swatch::Fill(HULL_COLOR), "final hull projection".to_owned()),
            (
                Swatch::Marker(ORIGIN_COLOR),
                "initial ignition point".to_owned(),
            ),
        ];
        for i in 0..d.routes.len() {
            legend.push((Swatch::Line(series_color(i)), format!("route {}", i + 1)));
        }
        let body = legend_and_body(root, &legend)?;
        let extra: Vec<&[[f64; 3]]> = d.routes.iter().map(|r| r.as_slice()).collect();
        for (cell, plane) in body.split_evenly((1, 3)).iter().zip(Plane::ALL) {
            let mut chart = hull_panel(cell, d, plane, &extra, false)?;
            for (i, route) in d.routes.iter().enumerate() {
                let color = series_color(i);
                let points: Vec<(f64, f64)> = route
                    .iter()
                    .filter(|p| finite3(p))
                    .map(|p| plane.project(p))
                    .collect();
                draw_polyline(&mut chart, points.iter().copied(), line_style(color), false)?;
                for w in points.windows(2) {
                    arrowhead(&mut chart, w[0], w[1], color)?;
                }
                if let Some(&end) = points.last().filter(|_| points.len() > 1) {
                    chart.draw_series([
                        Circle::new(end, 7, color.filled()),
                        Circle::new(end, 7, BLACK.stroke_width(1)),
                    ])?;
                }
            }
            // Origins last, so that the shared starting point stays visible.
            for route in &d.routes {
                if let Some(start) = route.iter().find(|p| finite3(p)) {
                    let s = plane.project(start);
                    chart.draw_series([
                        Circle::new(s, 8, ORIGIN_COLOR.filled()),
                        Circle::new(s, 8, BLACK.stroke_width(1)),
                    ])?;
                }
            }
        }
        Ok(())
    }
}

struct VolumeFigure<'a> {
    title: &'a str,
    runs: &'a [(String, Vec<VolumeSample>)],
}

impl VolumeFigure<'_> {
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        caption: &str,
        x_desc: &str,
        x_of: fn(&VolumeSample) -> f64,
        x_label: &dyn Fn(&f64) -> String,
    ) -> DrawResult<(), DB> {
        let mut x = Extent::default();
        let mut y = Extent::default();
        y.include(0.0);
        for (_, history) in self.runs {
            for s in history {
                if x_of(s).is_finite() && s.2.is_finite() {
                    x.include(x_of(s));
                    y.include(s.2);
                }
            }
        }
        let mut chart = linear_chart(area, caption, x.padded(0.02), y.padded(0.04))?;
        draw_mesh(&mut chart, x_desc, "hull volume (m³)", x_label)?;
        for (i, (_, history)) in self.runs.iter().enumerate() {
            let points = history.iter().map(|s| (x_of(s), s.2));
            draw_polyline(&mut chart, points, line_style(series_color(i)), false)?;
        }
        Ok(())
    }
}

impl Figure for VolumeFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1600, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<(), DB> {
        draw_title(root, self.title)?;
        let legend = line_legend(self.runs.iter().map(|(name, _)| name));
        let body = legend_and_body(root, &legend)?;
        let cells = body.split_evenly((1, 2));
        self.panel(
            &cells[0],
            "volume by iteration",
            "iteration (–)",
            |s| s.0 as f64,
            &integer_tick_label,
        )?;
        self.panel(
            &cells[1],
            "volume by wall time",
            "wall time (s)",
            |s| s.1,
            &tick_label,
        )
    }
}

struct HistogramFigure<'a> {
    times_s: &'a [f64],
}

/// Median of sorted finite values.
fn median(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some(0.5 * (sorted[n / 2 - 1] + sorted[n / 2])),
    }
}

/// Bin count by the Freedman-Diaconis rule (robust to the long right tail
/// of run times), falling back to sqrt(n) when the quartiles coincide.
fn bin_count(sorted: &[f64]) -> usize {
    let n = sorted.len();
    if n < 2 {
        return 1;
    }
    let q = |f: f64| sorted[((n - 1) as f64 * f).round() as usize];
    let iqr = q(0.75) - q(0.25);
    let range = sorted[n - 1] - sorted[0];
    let bins = if iqr > 0.0 && range > 0.0 {
        (range / (2.0 * iqr / (n as f64).cbrt())).ceil()
    } else {
        (n as f64).sqrt().ceil()
    };
    (bins as usize).clamp(5, 80)
}

/// Counts per bin over [lo, hi]; the top edge belongs to the last bin.
fn histogram(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<usize> {
    let mut counts = vec![0; bins];
    let width = (hi - lo) / bins as f64;
    for &v in values {
        let k = if width > 0.0 {
            (((v - lo) / width) as usize).min(bins - 1)
        } else {
            0
        };
        counts[k] += 1;
    }
    counts
}

impl Figure for HistogramFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<(), DB> {
        let mut sorted: Vec<f64> = self
            .times_s
            .iter()
            .copied()
            .filter(|t| t.is_finite())
            .collect();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        draw_title(root, &format!("Subproblem run time ({n} subproblems)"))?;
        let median = median(&sorted);
        let mean = (n > 0).then(|| sorted.iter().sum::<f64>() / n as f64);
        let median_color = RGBColor(200, 0, 0);
        let mean_color = RGBColor(0, 0, 0);
        let mut legend = vec![(Swatch::Fill(series_color(0)), "subproblems".to_owned())];
        if let (Some(m), Some(a)) = (median, mean) {
            legend.push((
                Swatch::Dashed(median_color),
                format!("median {} s", tick_label(&m)),
            ));
            legend.push((
                Swatch::Dashed(mean_color),
                format!("mean {} s", tick_label(&a)),
            ));
        }
        let body = legend_and_body(root, &legend)?;

        let (lo, hi) = match (sorted.first(), sorted.last()) {
            (Some(&a), Some(&b)) => (a, b),
            _ => (0.0, 1.0),
        };
        let bins = bin_count(&sorted);
        let counts = histogram(&sorted, lo, hi, bins);
        let mut x = Extent::default();
        x.include_all([lo, hi]);
        let mut y = Extent::default();
        y.include_all([
            0.0,
            counts.iter().copied().max().unwrap_or(0).max(1) as f64 * 1.08,
        ]);
        let mut chart = linear_chart(
            &body,
            "run-time distribution",
            x.padded(0.02),
            y.padded(0.0),
        )?;
        draw_mesh(
            &mut chart,
            "subproblem wall time (s)",
            "subproblems (count)",
            &tick_label,
        )?;
        let width = if hi > lo {
            (hi - lo) / bins as f64
        } else {
            1.0
        };
        let fill = series_color(0).mix(0.75).filled();
        let edge = series_color(0).stroke_width(1);
        chart.draw_series(counts.iter().enumerate().filter(|(_, &c)| c > 0).flat_map(
            |(k, &c)| {
                let x0 = lo + k as f64 * width;
                let corners = [(x0, 0.0), (x0 + width, c as f64)];
                [Rectangle::new(corners, fill), Rectangle::new(corners, edge)]
            },
        ))?;
        if let (Some(m), Some(a)) = (median, mean) {
            draw_vline(&mut chart, m, median_color.stroke_width(3), true)?;
            draw_vline(&mut chart, a, mean_color.stroke_width(2), true)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::test_support::{render, sample_reach};

    /// Column ranges of the three projection panels (1800 px wide figure),
    /// below the title and legend.
    fn panels() -> [((u32, u32), (u32, u32)); 3] {
        [0, 1, 2].map(|k| ((600 * k, 600 * (k + 1)), (110, 760)))
    }

    #[test]
    fn face_indices_must_name_vertices() {
        let mut d = sample_reach();
        let n = d.hull_vertices.len();
        d.hull_faces[3][2] = n;
        let err = hull_projections(Path::new("unused.png"), &d).unwrap_err();
        match err {
            PlotError::InvalidInput { field, value, .. } => {
                assert_eq!(field, "hull_faces[3][2]");
                assert_eq!(value, n.to_string());
            }
            other => panic!("unexpected error {other}"),
        }
        assert!(expansion_routes(Path::new("unused.png"), &d).is_err());
    }

    #[test]
    fn hull_and_extremal_paths_appear_in_every_projection() {
        let d = sample_reach();
        let px = render(&HullFigure { data: &d });
        for (x, y) in panels() {
            assert!(px.count_in(HULL_COLOR, x, y) > 500, "hull outline in {x:?}");
            for i in 0..d.extremal_paths.len() {
                assert!(
                    px.count_in(series_color(i), x, y) > 200,
                    "path {i} in {x:?}"
                );
            }
        }
    }

    #[test]
    fn routes_start_at_the_red_origin_in_every_projection() {
        let d = sample_reach();
        let px = render(&RoutesFigure { data: &d });
        for (x, y) in panels() {
            assert!(px.count_in(ORIGIN_COLOR, x, y) > 100, "origin in {x:?}");
            for i in 0..d.routes.len() {
                assert!(
                    px.count_in(series_color(i), x, y) > 100,
                    "route {i} in {x:?}"
                );
            }
        }
    }

    #[test]
    fn volume_is_drawn_against_iteration_and_wall_time() {
        let d = sample_reach();
        let runs = [("v".to_owned(), d.volume_history.clone())];
        let px = render(&VolumeFigure {
            title: "t",
            runs: &runs,
        });
        let rows = (100, 700);
        assert!(px.count_in(series_color(0), (0, 800), rows) > 800);
        assert!(px.count_in(series_color(0), (800, 1600), rows) > 800);
    }

    #[test]
    fn median_of_odd_and_even_samples() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[1.0, 2.0, 7.0]), Some(2.0));
        assert_eq!(median(&[1.0, 2.0, 4.0, 7.0]), Some(3.0));
    }

    #[test]
    fn histogram_counts_match_brute_force() {
        let d = sample_reach();
        let mut t = d.subproblem_times_s.clone();
        t.sort_by(f64::total_cmp);
        let (lo, hi) = (t[0], t[t.len() - 1]);
        let bins = bin_count(&t);
        let counts = histogram(&t, lo, hi, bins);
        assert_eq!(counts.iter().sum::<usize>(), t.len());
        let w = (hi - lo) / bins as f64;
        for (k, &c) in counts.iter().enumerate() {
            let (a, b) = (lo + k as f64 * w, lo + (k + 1) as f64 * w);
            let last = k + 1 == bins;
            let brute = t
                .iter()
                .filter(|&&v| v >= a && (v < b || (last && v <= hi)))
                .count();
            // Floating-point bin edges may move a value sitting on an edge.
            assert!(c.abs_diff(brute) <= 1, "bin {k}: {c} vs {brute}");
        }
    }

    #[test]
    fn bin_count_follows_freedman_diaconis() {
        // 64 values: quartile samples sorted[16] = 10 and sorted[47] = 20,
        // so IQR 10, width 2 * 10 / 64^(1/3) = 5, range 60: 12 bins.
        let mut v = vec![0.0; 16];
        v.extend((0..32).map(|i| 10.0 + 10.0 * i as f64 / 31.0));
        v.extend([60.0; 16]);
        assert_eq!(bin_count(&v), 12);
        // Identical values: sqrt rule, clamped to at least 5 bins.
        assert_eq!(bin_count(&[2.0; 9]), 5);
        assert_eq!(bin_count(&[2.0; 400]), 20);
        assert_eq!(histogram(&[2.0; 4], 2.0, 2.0, 5), vec![4, 0, 0, 0, 0]);
    }

    #[test]
    fn median_line_is_drawn() {
        let d = sample_reach();
        let px = render(&HistogramFigure {
            times_s: &d.subproblem_times_s,
        });
        assert!(px.count(RGBColor(200, 0, 0)) > 600);
        assert!(px.count_in(series_color(0), (100, 1200), (120, 800)) > 200);
    }
}
