//! Collects every field error of a scenario in one pass, so that a user (or
//! the HTTP service's 422 answer) sees all of them at once.

use super::error::FieldError;

#[derive(Debug, Default)]
pub(crate) struct Checker {
    pub errors: Vec<FieldError>,
}

impl Checker {
    pub fn fail(&mut self, field: &str, value: impl std::fmt::Debug, reason: &str) {
        self.errors.push(FieldError {
            field: field.to_string(),
            value: format!("{value:?}"),
            reason: reason.to_string(),
        });
    }

    /// Reports a non-finite value; true when the value is finite.
    pub fn finite(&mut self, field: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.fail(field, v, "must be a finite number");
            false
        }
    }

    /// Reports the first non-finite component; true when all are finite.
    pub fn finite_all(&mut self, field: &str, v: &[f64]) -> bool {
        if v.iter().all(|x| x.is_finite()) {
            true
        } else {
            self.fail(field, v, "every component must be a finite number");
            false
        }
    }

    pub fn positive(&mut self, field: &str, v: f64) -> bool {
        if !self.finite(field, v) {
            return false;
        }
        if v > 0.0 {
            true
        } else {
            self.fail(field, v, "must be positive");
            false
        }
    }

    pub fn non_negative(&mut self, field: &str, v: f64) -> bool {
        if !self.finite(field, v) {
            return false;
        }
        if v >= 0.0 {
            true
        } else {
            self.fail(field, v, "must not be negative");
            false
        }
    }

    pub fn positive_all(&mut self, field: &str, v: &[f64]) -> bool {
        if !self.finite_all(field, v) {
            return false;
        }
        if v.iter().all(|x| *x > 0.0) {
            true
        } else {
            self.fail(field, v, "every component must be positive");
            false
        }
    }

    /// lo < v < hi.
    pub fn open(&mut self, field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> bool {
        if !self.finite(field, v) {
            return false;
        }
        if v > lo && v < hi {
            true
        } else {
            self.fail(field, v, &format!("must lie in ({lo}, {hi}){unit}"));
            false
        }
    }

    /// lo < v <= hi.
    pub fn open_closed(&mut self, field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> bool {
        if !self.finite(field, v) {
            return false;
        }
        if v > lo && v <= hi {
            true
        } else {
            self.fail(field, v, &format!("must lie in ({lo}, {hi}]{unit}"));
            false
        }
    }

    /// lo <= v <= hi.
    pub fn closed(&mut self, field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> bool {
        if !self.finite(field, v) {
            return false;
        }
        if v >= lo && v <= hi {
            true
        } else {
            self.fail(field, v, &format!("must lie in [{lo}, {hi}]{unit}"));
            false
        }
    }

    pub fn at_least(&mut self, field: &str, v: usize, min: usize) {
        if v < min {
            self.fail(field, v, &format!("must be at least {min}"));
        }
    }
}
