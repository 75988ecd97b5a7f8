//! SCP convergence histories on a logarithmic cost axis.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::axis::{integer_tick_label, log_tick_label, Extent};
use super::render::{write_png, DrawResult, Figure};
use super::theme::{
    draw_polyline, draw_title, legend_and_body, line_style, series_color, text, Swatch, CAPTION_PX,
    DESC_PX, LABEL_PX, MARGIN_PX, X_LABEL_AREA_PX, Y_LABEL_AREA_PX,
};
use super::PlotError;

/// Writes the paper's "Convergence histories for the min-fuel and min-time
/// problems": penalized cost per SCP iteration (first entry = iteration 1)
/// on a log axis. `runs` are solid with filled markers, `reference`
/// histories dashed with hollow markers. Costs <= 0 or non-finite cannot
/// sit on a log axis and are skipped.
pub fn convergence(
    path: &Path,
    runs: &[(String, Vec<f64>)],
    reference: &[(String, Vec<f64>)],
) -> Result<(), PlotError> {
    write_png(path, &ConvergenceFigure { runs, reference })
}

pub(crate) struct ConvergenceFigure<'a> {
    pub(crate) runs: &'a [(String, Vec<f64>)],
    pub(crate) reference: &'a [(String, Vec<f64>)],
}

impl ConvergenceFigure<'_> {
    /// (history, colour, is reference) for every curve, in legend order.
    fn curves(&self) -> impl Iterator<Item = (&(String, Vec<f64>), RGBColor, bool)> {
        let runs = self
            .runs
            .iter()
            .enumerate()
            .map(|(i, r)| (r, series_color(i), false));
        let offset = self.runs.len();
        let refs = self
            .reference
            .iter()
            .enumerate()
            .map(move |(j, r)| (r, series_color(offset + j), true));
        runs.chain(refs)
    }
}

/// Iteration-numbered points with the values a log axis cannot show
/// turned into gaps.
fn log_points(history: &[f64]) -> impl Iterator<Item = (f64, f64)> + '_ {
    history
        .iter()
        .enumerate()
        .map(|(k, &c)| ((k + 1) as f64, if c > 0.0 { c } else { f64::NAN }))
}

impl Figure for ConvergenceFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<(), DB> {
        draw_title(root, "SCP convergence")?;
        let legend: Vec<(Swatch, String)> = self
            .curves()
            .map(|((name, _), color, is_ref)| {
                let swatch = if is_ref {
                    Swatch::Dashed(color)
                } else {
                    Swatch::Line(color)
                };
                (swatch, name.clone())
            })
            .collect();
        let body = legend_and_body(root, &legend)?;

        let mut cost = Extent::default();
        let mut iterations = 1usize;
        for ((_, history), _, _) in self.curves() {
            iterations = iterations.max(history.len());
            for &c in history {
                cost.include_positive(c);
            }
        }
        let x = 0.5..(iterations as f64 + 0.5);
        let mut chart = ChartBuilder::on(&body)
            .caption("penalized cost per iteration", text(CAPTION_PX))
            .margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX)
            .build_cartesian_2d(x, cost.log_padded(0.04).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("SCP iteration (–)")
            .y_desc("penalized cost (–)")
            .x_labels(iterations.min(15))
            .label_style(text(LABEL_PX))
            .axis_desc_style(text(DESC_PX))
            .x_label_formatter(&integer_tick_label)
            .y_label_formatter(&log_tick_label)
            .bold_line_style(RGBColor(215, 215, 215))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()?;
        for ((_, history), color, is_ref) in self.curves() {
            draw_polyline(&mut chart, log_points(history), line_style(color), is_ref)?;
            let marker = if is_ref {
                color.stroke_width(2)
            } else {
                color.filled()
            };
            chart.draw_series(
                log_points(history)
                    .filter(|p| p.1.is_finite())
                    .map(|p| Circle::new(p, 5, marker)),
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::test_support::{png_header_size, render, temp_png};

    fn reference_like(n: usize, last: f64) -> Vec<f64> {
        // Geometric decay from 2.6e6 to `last`, the shape of the paper's runs.
        let ratio = (last / 2.6e6f64).powf(1.0 / (n - 1) as f64);
        (0..n).map(|k| 2.6e6 * ratio.powi(k as i32)).collect()
    }

    #[test]
    fn every_history_is_drawn_in_its_colour() {
        let runs = vec![("min-fuel".to_owned(), reference_like(26, 1.0))];
        let reference = vec![("min-fuel (reference)".to_owned(), reference_like(28, 7.0))];
        let fig = ConvergenceFigure {
            runs: &runs,
            reference: &reference,
        };
        let px = render(&fig);
        assert!(px.count(series_color(0)) > 500, "run curve missing");
        assert!(px.count(series_color(1)) > 500, "reference curve missing");
        assert!(px.count(series_color(2)) == 0, "no third curve was given");
    }

    #[test]
    fn nonpositive_nan_and_empty_histories_do_not_fail() {
        let runs = vec![
            ("bad".to_owned(), vec![f64::NAN, 0.0, -1.0, f64::INFINITY]),
            ("empty".to_owned(), vec![]),
            ("one".to_owned(), vec![3.0]),
        ];
        let fig = ConvergenceFigure {
            runs: &runs,
            reference: &[],
        };
        let px = render(&fig);
        // The single valid cost is still visible as a marker.
        assert!(px.count(series_color(2)) > 20);
        let path = temp_png("convergence-empty");
        convergence(&path, &[], &[]).unwrap();
        assert_eq!(png_header_size(&path), (1200, 800));
        std::fs::remove_file(&path).unwrap();
    }
}
