//! Gridded lookup tables: parsing of long-format CSV into rectangular grids,
//! and clamped multilinear interpolation generic over [`Real`].

use crate::scalar::Real;
use std::collections::BTreeMap;

/// Why a table could not be loaded.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum TableError {
    #[error("table `{table}`: {reason}")]
    Invalid { table: String, reason: String },
}

fn invalid(table: &str, reason: impl Into<String>) -> TableError {
    TableError::Invalid {
        table: table.to_string(),
        reason: reason.into(),
    }
}

/// A rectangular grid of `D` axes with any number of value columns, stored
/// row-major (last axis fastest).
#[derive(Debug, Clone)]
pub struct GridTable<const D: usize> {
    pub name: String,
    pub axis_names: [String; D],
    pub axes: [Vec<f64>; D],
    pub column_names: Vec<String>,
    /// `values[c][flat]`.
    pub values: Vec<Vec<f64>>,
}

/// Where `x` falls on `axis`: the lower cell index and the (clamped) fraction.
/// Where `x` falls on `axis`: the lower cell index, the (clamped) fraction
/// and the fraction's derivative with respect to `x` (zero where clamped).
#[inline]
fn locate(axis: &[f64], x: f64) -> (usize, f64, f64) {
    let n = axis.len();
    if n == 1 {
        return (0, 0.0, 0.0);
    }
    if x.is_nan() || x <= axis[0] {
        // NaN clamps to the first cell too.
        return (0, 0.0, 0.0);
    }
    if x >= axis[n - 1] {
        return (n - 2, 1.0, 0.0);
    }
    // partition_point: first index with axis[i] > x.
    let i = (axis.partition_point(|&a| a <= x) - 1).min(n - 2);
    let width = axis[i + 1] - axis[i];
    (i, (x - axis[i]) / width, 1.0 / width)
}

impl<const D: usize> GridTable<D> {
    /// Parses a long-format CSV: one row per grid point, `axis_names` columns
    /// give the coordinates, `column_names` the values. `nan_ok` names the
    /// value columns in which NaN is allowed.
    pub fn from_csv(
        name: &str,
        text: &str,
        axis_names: [&str; D],
        column_names: &[&str],
        nan_ok: &[&str],
    ) -> Result<Self, TableError> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let headers = reader
            .headers()
            .map_err(|e| invalid(name, format!("unreadable header: {e}")))?
            .clone();
        let find = |col: &str| -> Result<usize, TableError> {
            headers
                .iter()
                .position(|h| h == col)
                .ok_or_else(|| invalid(name, format!("missing column `{col}`")))
        };
        let axis_idx: Vec<usize> = axis_names
            .iter()
            .map(|a| find(a))
            .collect::<Result<_, _>>()?;
        let col_idx: Vec<usize> = column_names
            .iter()
            .map(|c| find(c))
            .collect::<Result<_, _>>()?;

        let mut rows: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for (line, rec) in reader.records().enumerate() {
            let rec = rec.map_err(|e| invalid(name, format!("row {}: {e}", line + 2)))?;
            let parse = |i: usize, col: &str, allow_nan: bool| -> Result<f64, TableError> {
                let s = rec.get(i).unwrap_or("");
                let v: f64 = s.parse().map_err(|_| {
                    invalid(
                        name,
                        format!("row {}, column `{col}`: `{s}` is not a number", line + 2),
                    )
                })?;
                if v.is_nan() && !allow_nan {
                    return Err(invalid(
                        name,
                        format!(
                            "row {}, column `{col}`: NaN where none is allowed",
                            line + 2
                        ),
                    ));
                }
                if v.is_infinite() {
                    return Err(invalid(
                        name,
                        format!("row {}, column `{col}`: infinite value", line + 2),
                    ));
                }
                Ok(v)
            };
            let coords = axis_idx
                .iter()
                .zip(axis_names.iter())
                .map(|(&i, c)| parse(i, c, false))
                .collect::<Result<Vec<_>, _>>()?;
            let vals = col_idx
                .iter()
                .zip(column_names.iter())
                .map(|(&i, c)| parse(i, c, nan_ok.contains(c)))
                .collect::<Result<Vec<_>, _>>()?;
            rows.push((coords, vals));
        }
        if rows.is_empty() {
            return Err(invalid(name, "no data rows"));
        }
        // Axes: the distinct coordinate values, sorted.
        let mut axes: [Vec<f64>; D] = std::array::from_fn(|_| Vec::new());
        for (d, axis) in axes.iter_mut().enumerate() {
            let mut v: Vec<f64> = rows.iter().map(|r| r.0[d]).collect();
            v.sort_by(|a, b| a.total_cmp(b));
            v.dedup();
            *axis = v;
        }
        let index: Vec<BTreeMap<u64, usize>> = axes
            .iter()
            .map(|a| {
                a.iter()
                    .enumerate()
                    .map(|(i, v)| (v.to_bits(), i))
                    .collect()
            })
            .collect();
        // u128: with garbage input the axes' product can exceed usize before
        // the rectangularity check rejects it.
        let flat_of = |coords: &[f64]| -> u128 {
            let mut flat = 0u128;
            for d in 0..D {
                flat = flat * axes[d].len() as u128 + index[d][&coords[d].to_bits()] as u128;
            }
            flat
        };
        // Duplicates first: a repeated grid point also breaks the row count,
        // and "appears twice" is the message that tells the user what to fix.
        let mut seen: BTreeMap<u128, usize> = BTreeMap::new();
        for (k, (coords, _)) in rows.iter().enumerate() {
            if let Some(prev) = seen.insert(flat_of(coords), k) {
                return Err(invalid(
                    name,
                    format!(
                        "grid point {coords:?} appears twice (rows {} and {}): axis values must be strictly increasing and the grid rectangular",
                        prev + 2,
                        k + 2
                    ),
                ));
            }
        }
        let total: u128 = axes.iter().map(|a| a.len() as u128).product();
        if total != rows.len() as u128 {
            return Err(invalid(
                name,
                format!(
                    "grid is not rectangular: {} rows but the axes ({}) span {} points",
                    rows.len(),
                    axes.iter()
                        .zip(axis_names.iter())
                        .map(|(a, n)| format!("{n}: {}", a.len()))
                        .collect::<Vec<_>>()
                        .join(", "),
                    total
                ),
            ));
        }
        let total = rows.len();
        let mut values = vec![vec![f64::NAN; total]; column_names.len()];
        for (coords, vals) in &rows {
            let flat = flat_of(coords) as usize;
            for (c, v) in vals.iter().enumerate() {
                values[c][flat] = *v;
            }
        }
        let t = Self {
            name: name.to_string(),
            axis_names: axis_names.map(|s| s.to_string()),
            axes,
            column_names: column_names.iter().map(|s| s.to_string()).collect(),
            values,
        };
        t.validate()?;
        Ok(t)
    }

    /// Checks the invariants interpolation relies on.
    pub fn validate(&self) -> Result<(), TableError> {
        for (axis, an) in self.axes.iter().zip(self.axis_names.iter()) {
            if axis.is_empty() {
                return Err(invalid(&self.name, format!("axis `{an}` is empty")));
            }
            for w in axis.windows(2) {
                if w[1].is_nan() || w[1] <= w[0] {
                    return Err(invalid(
                        &self.name,
                        format!(
                            "axis `{an}` is not strictly increasing ({} then {})",
                            w[0], w[1]
                        ),
                    ));
                }
            }
        }
        let total: usize = self.axes.iter().map(|a| a.len()).product();
        for (c, v) in self.column_names.iter().zip(self.values.iter()) {
            if v.len() != total {
                return Err(invalid(
                    &self.name,
                    format!("column `{c}` has {} values, grid needs {total}", v.len()),
                ));
            }
        }
        Ok(())
    }

    /// Index of a value column by name.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.column_names.iter().position(|c| c == name)
    }

    /// Clamped multilinear interpolation of several columns at once (they
    /// share the cell search and weights).
    pub fn interp<S: Real, const C: usize>(&self, at: [S; D], cols: [usize; C]) -> [S; C] {
        // The interpolant and its gradient are computed in plain f64, then
        // attached to the inputs' derivatives by the chain rule: D scalings
        // per column instead of 2^D products of dual numbers.
        let mut cell = [0usize; D];
        let mut frac = [0.0f64; D];
        // d(frac)/d(input): 0 where clamped.
        let mut dfrac = [0.0f64; D];
        for d in 0..D {
            let (i, t, dt) = locate(&self.axes[d], at[d].val());
            cell[d] = i;
            frac[d] = t;
            dfrac[d] = dt;
        }
        if !S::has_derivatives() {
            return self.interp_value(&cell, &frac, cols).map(S::cst);
        }
        let mut value = [0.0f64; C];
        let mut grad = [[0.0f64; D]; C];
        for corner in 0..(1usize << D) {
            let mut w = 1.0;
            let mut dw = [1.0f64; D];
            let mut flat = 0usize;
            let mut skip = false;
            for d in 0..D {
                let bit = (corner >> (D - 1 - d)) & 1;
                let n = self.axes[d].len();
                let idx = cell[d] + bit;
                if idx >= n {
                    // Single-point axis: only the lower corner exists.
                    skip = true;
                    break;
                }
                let (f, df) = if bit == 1 {
                    (frac[d], 1.0)
                } else {
                    (1.0 - frac[d], -1.0)
                };
                for (e, g) in dw.iter_mut().enumerate() {
                    *g *= if e == d { df * dfrac[d] } else { f };
                }
                w *= f;
                flat = flat * n + idx;
            }
            if skip {
                continue;
            }
            for (k, &c) in cols.iter().enumerate() {
                let v = self.values[c][flat];
                value[k] += w * v;
                for d in 0..D {
                    grad[k][d] += dw[d] * v;
                }
            }
        }
        let mut out = [S::cst(0.0); C];
        for k in 0..C {
            let mut acc = S::cst(value[k]);
            for d in 0..D {
                if grad[k][d] != 0.0 {
                    acc += (at[d] - at[d].val()) * grad[k][d];
                }
            }
            out[k] = acc;
        }
        out
    }

    /// The interpolant alone, for plain evaluation: [`Self::interp`]'s
    /// corner weights without their gradients.
    fn interp_value<const C: usize>(
        &self,
        cell: &[usize; D],
        frac: &[f64; D],
        cols: [usize; C],
    ) -> [f64; C] {
        let mut value = [0.0f64; C];
        'corners: for corner in 0..(1usize << D) {
            let mut w = 1.0;
            let mut flat = 0usize;
            for d in 0..D {
                let bit = (corner >> (D - 1 - d)) & 1;
                let n = self.axes[d].len();
                let idx = cell[d] + bit;
                if idx >= n {
                    // Single-point axis: only the lower corner exists.
                    continue 'corners;
                }
                w *= if bit == 1 { frac[d] } else { 1.0 - frac[d] };
                flat = flat * n + idx;
            }
            for (k, &c) in cols.iter().enumerate() {
                value[k] += w * self.values[c][flat];
            }
        }
        value
    }
}

/// A one-axis table.
pub type Table1 = GridTable<1>;
/// A two-axis table.
pub type Table2 = GridTable<2>;
/// A three-axis table.
pub type Table3 = GridTable<3>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_is_exact_on_bilinear_data() {
        let mut csv = String::from("x,y,f\n");
        for x in [0.0, 1.0, 3.0] {
            for y in [-1.0, 2.0] {
                csv += &format!("{x},{y},{}\n", 2.0 * x - y + 0.5 * x * y);
            }
        }
        let t = Table2::from_csv("t", &csv, ["x", "y"], &["f"], &[]).unwrap();
        for (x, y) in [(0.5f64, 0.0f64), (2.0, 1.5), (2.9, -0.9)] {
            let [f] = t.interp([x, y], [0]);
            assert!((f - (2.0 * x - y + 0.5 * x * y)).abs() < 1e-12);
        }
        // Clamped outside.
        let [f] = t.interp([5.0f64, 2.0], [0]);
        assert!((f - (6.0 - 2.0 + 3.0)).abs() < 1e-12);
    }

    /// Plain evaluation takes the value-only path: on trilinear data it is
    /// exact, inside and clamped outside the grid and on a single-point
    /// axis, and it is the dual evaluation's value bit for bit (the same
    /// corner weights in the same order).
    #[test]
    fn plain_interpolation_is_the_dual_value() {
        use num_dual::DualSVec64;
        type D = DualSVec64<3>;
        let f = |x: f64, y: f64, z: f64| 1.0 + 2.0 * x - y + 0.5 * x * y * z + 3.0 * z;
        let mut csv = String::from("x,y,z,f,g\n");
        for x in [0.0, 1.0, 3.0] {
            for y in [-1.0, 2.0, 2.5] {
                for z in [0.0, 0.5] {
                    csv += &format!("{x},{y},{z},{},{}\n", f(x, y, z), -f(x, y, z));
                }
            }
        }
        let t = Table3::from_csv("t", &csv, ["x", "y", "z"], &["f", "g"], &[]).unwrap();
        let mut flat = String::from("x,y,z,f\n");
        for x in [0.0, 1.0] {
            flat += &format!("{x},0,0,{}\n", f(x, 0.0, 0.0));
        }
        let single = Table3::from_csv("s", &flat, ["x", "y", "z"], &["f"], &[]).unwrap();
        let points: [[f64; 3]; 4] = [
            [0.5, 0.0, 0.25],
            [2.0, 2.2, 0.1],
            [2.9, -0.9, 0.49],
            [5.0, 3.0, -1.0],
        ];
        for p in points {
            let [a, b] = t.interp(p, [0, 1]);
            let clamped = [
                p[0].clamp(0.0, 3.0),
                p[1].clamp(-1.0, 2.5),
                p[2].clamp(0.0, 0.5),
            ];
            let want = f(clamped[0], clamped[1], clamped[2]);
            assert!((a - want).abs() < 1e-12, "{a} against {want} at {p:?}");
            assert_eq!(b, -a);
            let at = p.map(D::from_re);
            let [da, db] = t.interp(at, [0, 1]);
            assert_eq!(
                (a.to_bits(), b.to_bits()),
                (da.re.to_bits(), db.re.to_bits())
            );
            let [s] = single.interp(p, [0]);
            let [ds] = single.interp(at, [0]);
            assert!((s - f(p[0].clamp(0.0, 1.0), 0.0, 0.0)).abs() < 1e-12);
            assert_eq!(s.to_bits(), ds.re.to_bits());
        }
    }

    #[test]
    fn rejects_non_rectangular_and_missing_and_nan() {
        let csv = "x,y,f\n0,0,1\n0,1,2\n1,0,3\n";
        let e = Table2::from_csv("t", csv, ["x", "y"], &["f"], &[]).unwrap_err();
        assert!(e.to_string().contains("not rectangular"), "{e}");
        let e = Table2::from_csv("t", csv, ["x", "y"], &["g"], &[]).unwrap_err();
        assert!(e.to_string().contains("missing column `g`"), "{e}");
        let csv = "x,f\n0,1\n1,NaN\n";
        let e = Table1::from_csv("t", csv, ["x"], &["f"], &[]).unwrap_err();
        assert!(e.to_string().contains("NaN"), "{e}");
        assert!(Table1::from_csv("t", csv, ["x"], &["f"], &["f"]).is_ok());
        let csv = "x,f\n0,1\n0,2\n";
        let e = Table1::from_csv("t", csv, ["x"], &["f"], &[]).unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
    }
}
