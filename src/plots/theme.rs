//! The shared look of every figure: fonts, colours, chart frames, legends.

use std::ops::Range;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axis::{finite_runs, tick_label};
use super::font::FAMILY;
use super::render::DrawResult;

/// Figure title.
pub(crate) const TITLE_PX: u32 = 32;
/// Panel caption.
pub(crate) const CAPTION_PX: u32 = 24;
/// Axis description ("t (s)").
pub(crate) const DESC_PX: u32 = 20;
/// Tick labels and legend entries.
pub(crate) const LABEL_PX: u32 = 18;

pub(crate) const LINE_WIDTH: u32 = 2;

const SERIES: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(127, 127, 127),
    // Red last: it marks the initial ignition point in the reach figures.
    RGBColor(214, 39, 40),
];

/// Limits and other constraint lines.
pub(crate) const LIMIT_COLOR: RGBColor = RGBColor(0, 0, 0);
/// Construction lines such as the glideslope cone.
pub(crate) const GUIDE_COLOR: RGBColor = RGBColor(130, 130, 130);
/// Reachable-set shading and outline.
pub(crate) const HULL_COLOR: RGBColor = RGBColor(96, 108, 120);
/// The initialization trajectory's ignition point, red as in the paper.
pub(crate) const ORIGIN_COLOR: RGBColor = RGBColor(220, 0, 0);

pub(crate) fn series_color(i: usize) -> RGBColor {
    SERIES[i % SERIES.len()]
}

pub(crate) fn text(px: u32) -> TextStyle<'static> {
    TextStyle::from((FAMILY, px).into_font()).color(&BLACK)
}

pub(crate) fn line_style(color: RGBColor) -> ShapeStyle {
    color.stroke_width(LINE_WIDTH)
}

pub(crate) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

pub(crate) const MARGIN_PX: u32 = 12;
pub(crate) const X_LABEL_AREA_PX: u32 = 56;
pub(crate) const Y_LABEL_AREA_PX: u32 = 96;

/// A captioned panel with linear axes.
pub(crate) fn linear_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: Range<f64>,
    y: Range<f64>,
) -> DrawResult<Chart<'a, DB>, DB> {
    ChartBuilder::on(area)
        .caption(caption, text(CAPTION_PX))
        .margin(MARGIN_PX)
        .x_label_area_size(X_LABEL_AREA_PX)
        .y_label_area_size(Y_LABEL_AREA_PX)
        .build_cartesian_2d(x, y)
}

/// Grid, ticks and axis descriptions of a linear panel.
pub(crate) fn draw_mesh<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    x_desc: &str,
    y_desc: &str,
    x_label: &dyn Fn(&f64) -> String,
) -> DrawResult<(), DB> {
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(7)
        .y_labels(7)
        .label_style(text(LABEL_PX))
        .axis_desc_style(text(DESC_PX))
        .x_label_formatter(x_label)
        .y_label_formatter(&tick_label)
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(240, 240, 240))
        .draw()
}

/// Draws a polyline broken at non-finite points; isolated points become
/// dots so that a single valid sample is still visible.
pub(crate) fn draw_polyline<DB, CT>(
    chart: &mut ChartContext<'_, DB, CT>,
    points: impl IntoIterator<Item = (f64, f64)>,
    style: ShapeStyle,
    dashed: bool,
) -> DrawResult<(), DB>
where
    DB: DrawingBackend,
    CT: CoordTranslate<From = (f64, f64)>,
{
    for run in finite_runs(points) {
        if run.len() == 1 {
            chart.draw_series(std::iter::once(Circle::new(
                run[0],
                3,
                style.color.filled(),
            )))?;
        } else if dashed {
            chart.draw_series(DashedLineSeries::new(run, 10, 6, style))?;
        } else {
            chart.draw_series(LineSeries::new(run, style))?;
        }
    }
    Ok(())
}

/// A horizontal constraint line across the whole panel.
pub(crate) fn draw_hline<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    y: f64,
    style: ShapeStyle,
) -> DrawResult<(), DB> {
    if !y.is_finite() {
        return Ok(());
    }
    let x = chart.x_range();
    draw_polyline(chart, [(x.start, y), (x.end, y)], style, true)
}

/// A vertical marker line across the whole panel.
pub(crate) fn draw_vline<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    x: f64,
    style: ShapeStyle,
    dashed: bool,
) -> DrawResult<(), DB> {
    if !x.is_finite() {
        return Ok(());
    }
    let y = chart.y_range();
    draw_polyline(chart, [(x, y.start), (x, y.end)], style, dashed)
}

/// What a legend entry shows next to its label.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Swatch {
    Line(RGBColor),
    Dashed(RGBColor),
    Marker(RGBColor),
    Fill(RGBColor),
}

const SWATCH_PX: i32 = 40;
const ROW_PX: i32 = 30;

fn draw_swatch<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    swatch: Swatch,
    x: i32,
    y: i32,
) -> DrawResult<(), DB> {
    let ends = vec![(x, y), (x + SWATCH_PX, y)];
    match swatch {
        Swatch::Line(c) => area.draw(&PathElement::new(ends, line_style(c))),
        Swatch::Dashed(c) => area.draw(&DashedPathElement::new(ends, 8, 5, line_style(c))),
        Swatch::Marker(c) => {
            let centre = (x + SWATCH_PX / 2, y);
            area.draw(&Circle::new(centre, 7, c.filled()))?;
            area.draw(&Circle::new(centre, 7, BLACK.stroke_width(1)))
        }
        Swatch::Fill(c) => {
            let corners = [(x, y - 9), (x + SWATCH_PX, y + 9)];
            area.draw(&Rectangle::new(corners, c.mix(0.3).filled()))?;
            area.draw(&Rectangle::new(corners, c.stroke_width(2)))
        }
    }
}

/// A centred legend, wrapped over as many rows as needed, whose first row
/// is centred on `top + ROW_PX / 2`. Returns the height it used.
pub(crate) fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(Swatch, String)],
    top: i32,
) -> DrawResult<i32, DB> {
    let style = text(LABEL_PX);
    let width = area.dim_in_pixel().0 as i32;
    let mut widths = Vec::with_capacity(entries.len());
    for (_, label) in entries {
        let (w, _) = area.estimate_text_size(label, &style)?;
        widths.push(SWATCH_PX + 8 + w as i32 + 28);
    }
    let mut rows: Vec<Range<usize>> = Vec::new();
    let mut start = 0;
    let mut used = 0;
    for (i, w) in widths.iter().enumerate() {
        if i > start && used + w > width - 40 {
            rows.push(start..i);
            start = i;
            used = 0;
        }
        used += w;
    }
    if start < entries.len() {
        rows.push(start..entries.len());
    }
    let label_style = style.pos(Pos::new(HPos::Left, VPos::Center));
    for (r, row) in rows.iter().enumerate() {
        let row_width: i32 = widths[row.clone()].iter().sum();
        let mut x = (width - row_width).max(0) / 2;
        let y = top + ROW_PX / 2 + r as i32 * ROW_PX;
        for i in row.clone() {
            let (swatch, label) = &entries[i];
            draw_swatch(area, *swatch, x, y)?;
            area.draw_text(label, &label_style, (x + SWATCH_PX + 8, y))?;
            x += widths[i];
        }
    }
    Ok(rows.len() as i32 * ROW_PX)
}

/// Figure title centred at the top of `area`.
/// Draws the legend under the title and returns the area below it.
pub(crate) fn legend_and_body<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    entries: &[(Swatch, String)],
) -> DrawResult<DrawingArea<DB, Shift>, DB> {
    let legend_height = draw_legend(root, entries, 50)?;
    Ok(root.split_vertically(50 + legend_height + 6).1)
}

/// One solid-line entry per named series, in series colours.
pub(crate) fn line_legend<'a>(names: impl Iterator<Item = &'a String>) -> Vec<(Swatch, String)> {
    names
        .enumerate()
        .map(|(i, name)| (Swatch::Line(series_color(i)), name.clone()))
        .collect()
}

pub(crate) fn draw_title<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
) -> DrawResult<(), DB> {
    let width = area.dim_in_pixel().0 as i32;
    let style = text(TITLE_PX).pos(Pos::new(HPos::Center, VPos::Top));
    area.draw_text(title, &style, (width / 2, 10))
}
