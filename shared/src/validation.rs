//! Field-by-field validation of a parameter set. Each set (optimizer
//! settings, lander parameters, phases) has one `validate()` that lists
//! every bad field at once, so that a user, or the HTTP service's 422
//! answer, sees all of them; a scenario embeds the sets and prefixes their
//! field names with its section.

/// One field that fails validation.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FieldError {
    /// Dotted path of the key, e.g. `vehicle.m_dry_kg`.
    pub field: String,
    /// The offending value as written back (Rust debug formatting).
    pub value: String,
    /// Why it is rejected.
    pub reason: String,
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` = {}: {}", self.field, self.value, self.reason)
    }
}

/// The errors of one validation, separated by "; ".
pub fn describe(errors: &[FieldError]) -> String {
    errors
        .iter()
        .map(|e| e.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

/// Collects the field errors of one validation pass.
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

    /// Ok when nothing failed, else every error.
    pub fn finish(self) -> Result<(), Vec<FieldError>> {
        if self.errors.is_empty() {
            Ok(())
        } else {
            Err(self.errors)
        }
    }

    /// Takes the errors of an embedded parameter set, its field names
    /// prefixed with `section.` (unchanged when `section` is empty).
    pub fn embed(&mut self, section: &str, result: Result<(), Vec<FieldError>>) {
        for mut e in result.err().unwrap_or_default() {
            if !section.is_empty() {
                e.field = format!("{section}.{}", e.field);
            }
            self.errors.push(e);
        }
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

    /// `v` must exceed `other`, the value of field `other_field` (both
    /// already checked on their own).
    pub fn exceeds(&mut self, field: &str, v: f64, other_field: &str, other: f64) -> bool {
        let ok = v > other;
        if !ok {
            self.fail(field, v, &format!("must exceed {other_field} = {other}"));
        }
        ok
    }

    pub fn at_least(&mut self, field: &str, v: usize, min: usize) {
        if v < min {
            self.fail(field, v, &format!("must be at least {min}"));
        }
    }
}
