//! Axis extents and tick labels that stay valid for any data: empty,
//! constant, or containing NaN and infinities.

use std::ops::Range;

/// The smallest interval holding every finite value seen so far.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Extent {
    lo: f64,
    hi: f64,
}

impl Default for Extent {
    fn default() -> Self {
        Self {
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }
}

impl Extent {
    pub(crate) fn include(&mut self, v: f64) {
        if v.is_finite() {
            self.lo = self.lo.min(v);
            self.hi = self.hi.max(v);
        }
    }

    pub(crate) fn include_all(&mut self, values: impl IntoIterator<Item = f64>) {
        for v in values {
            self.include(v);
        }
    }

    /// Only strictly positive values can sit on a logarithmic axis.
    pub(crate) fn include_positive(&mut self, v: f64) {
        if v > 0.0 {
            self.include(v);
        }
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.lo > self.hi
    }

    pub(crate) fn bounds(&self) -> Option<(f64, f64)> {
        (!self.is_empty()).then_some((self.lo, self.hi))
    }

    /// A linear axis range widened by `frac` of its width on each side,
    /// never empty nor of zero width (plotters needs lo < hi).
    pub(crate) fn padded(&self, frac: f64) -> Range<f64> {
        let Some((lo, hi)) = self.bounds() else {
            return 0.0..1.0;
        };
        let width = hi - lo;
        if !width.is_finite() {
            // Values near f64::MAX: any margin would overflow.
            return lo..hi;
        }
        if width <= f64::EPSILON * lo.abs().max(hi.abs()) {
            let half = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
            return (lo - half)..(hi + half);
        }
        (lo - frac * width)..(hi + frac * width)
    }

    /// A logarithmic axis range with a margin of `frac` decades on each
    /// side; `1..10` when no positive value was seen.
    pub(crate) fn log_padded(&self, frac: f64) -> Range<f64> {
        let Some((lo, hi)) = self.bounds() else {
            return 1.0..10.0;
        };
        let (llo, lhi) = (lo.log10(), hi.log10());
        let width = (lhi - llo).max(1.0);
        10f64.powf(llo - frac * width)..10f64.powf(lhi + frac * width)
    }
}

/// Splits a polyline at non-finite points, so a NaN breaks the line instead
/// of silently joining its neighbours.
pub(crate) fn finite_runs(points: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut current = Vec::new();
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            current.push((x, y));
        } else if !current.is_empty() {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        runs.push(current);
    }
    runs
}

/// Tick label for a linear axis: plain decimals in the everyday range,
/// scientific notation for very large or very small magnitudes.
pub(crate) fn tick_label(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        return "0".to_owned();
    }
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_owned()
    } else {
        s.to_owned()
    }
}

/// Tick label for a logarithmic axis, whose ticks sit at powers of ten.
pub(crate) fn log_tick_label(v: &f64) -> String {
    format!("{v:.0e}")
}

/// Tick label for an axis of whole numbers (iterations).
pub(crate) fn integer_tick_label(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-6 {
        format!("{}", v.round())
    } else {
        String::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_extent_gives_unit_ranges() {
        let e = Extent::default();
        assert!(e.is_empty());
        assert_eq!(e.padded(0.05), 0.0..1.0);
        assert_eq!(e.log_padded(0.05), 1.0..10.0);
    }

    #[test]
    fn non_finite_values_are_ignored() {
        let mut e = Extent::default();
        e.include_all([f64::NAN, 2.0, f64::INFINITY, -3.0, f64::NEG_INFINITY]);
        assert_eq!(e.bounds(), Some((-3.0, 2.0)));
        let r = e.padded(0.1);
        assert!((r.start - (-3.5)).abs() < 1e-12 && (r.end - 2.5).abs() < 1e-12);
    }

    #[test]
    fn constant_data_gets_a_nonzero_width() {
        let mut e = Extent::default();
        e.include_all([5.0, 5.0]);
        let r = e.padded(0.05);
        assert!((r.start - 4.5).abs() < 1e-12 && (r.end - 5.5).abs() < 1e-12);
        let mut z = Extent::default();
        z.include(0.0);
        assert_eq!(z.padded(0.05), -1.0..1.0);
    }

    #[test]
    fn log_range_ignores_nonpositive_values_and_pads_in_decades() {
        let mut e = Extent::default();
        for v in [0.0, -4.0, 1.0, 1e4, f64::NAN] {
            e.include_positive(v);
        }
        // 4 decades wide, 0.1 of that (0.4 decades) on each side.
        let r = e.log_padded(0.1);
        assert!((r.start.log10() - (-0.4)).abs() < 1e-12);
        assert!((r.end.log10() - 4.4).abs() < 1e-12);
    }

    #[test]
    fn runs_break_at_non_finite_points() {
        let pts = [
            (0.0, 1.0),
            (1.0, f64::NAN),
            (2.0, 3.0),
            (3.0, 4.0),
            (f64::INFINITY, 0.0),
        ];
        assert_eq!(
            finite_runs(pts),
            vec![vec![(0.0, 1.0)], vec![(2.0, 3.0), (3.0, 4.0)]]
        );
        assert!(finite_runs([(f64::NAN, 0.0)]).is_empty());
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(&0.0), "0");
        assert_eq!(tick_label(&-0.0), "0");
        assert_eq!(tick_label(&12000.0), "12000");
        assert_eq!(tick_label(&0.25), "0.25");
        assert_eq!(tick_label(&2.5e6), "2.5e6");
        assert_eq!(tick_label(&-1.5e-4), "-1.5e-4");
        assert_eq!(log_tick_label(&1000.0), "1e3");
        assert_eq!(integer_tick_label(&3.0), "3");
        assert_eq!(integer_tick_label(&2.5), "");
    }
}
