//! Cost curves of the benches: a measured cost (e.g. microseconds per
//! result) against a size (e.g. points in the hull), both on log axes, one
//! line per run.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::axis::{log_tick_label, Extent};
use super::render::{write_png, DrawResult, Figure};
use super::theme::{
    draw_polyline, draw_title, legend_and_body, line_legend, line_style, series_color, text,
    CAPTION_PX, DESC_PX, LABEL_PX, MARGIN_PX, X_LABEL_AREA_PX, Y_LABEL_AREA_PX,
};
use super::PlotError;

/// Writes microseconds per result against results applied, one line per
/// labelled run; non-positive values are skipped.
pub fn cost_per_result(path: &Path, runs: &[(String, Vec<(f64, f64)>)]) -> Result<(), PlotError> {
    write_png(path, &CostFigure { runs })
}

struct CostFigure<'a> {
    runs: &'a [(String, Vec<(f64, f64)>)],
}

impl Figure for CostFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<(), DB> {
        draw_title(root, "Cost per result")?;
        let legend = line_legend(self.runs.iter().map(|(name, _)| name));
        let body = legend_and_body(root, &legend)?;
        let (mut x, mut y) = (Extent::default(), Extent::default());
        for (_, points) in self.runs {
            for &(px, py) in points {
                if px > 0.0 && py > 0.0 {
                    x.include_positive(px);
                    y.include_positive(py);
                }
            }
        }
        let mut chart = ChartBuilder::on(&body)
            .caption("mean per window of results", text(CAPTION_PX))
            .margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX)
            .build_cartesian_2d(
                x.log_padded(0.02).log_scale(),
                y.log_padded(0.04).log_scale(),
            )?;
        chart
            .configure_mesh()
            .x_desc("results applied (–)")
            .y_desc("cost per result (µs)")
            .label_style(text(LABEL_PX))
            .axis_desc_style(text(DESC_PX))
            .x_label_formatter(&log_tick_label)
            .y_label_formatter(&log_tick_label)
            .bold_line_style(RGBColor(215, 215, 215))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()?;
        for (i, (_, points)) in self.runs.iter().enumerate() {
            let positive = points.iter().map(|&(px, py)| {
                if px > 0.0 && py > 0.0 {
                    (px, py)
                } else {
                    (f64::NAN, f64::NAN)
                }
            });
            draw_polyline(&mut chart, positive, line_style(series_color(i)), false)?;
        }
        Ok(())
    }
}
