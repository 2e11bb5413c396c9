//! The parameter-range error and its two common checks, below the models, the funnel and the
//! scenario (each validates its own fields with them; the scenario only prefixes the section).

/// A parameter outside its allowed range: the field, the value and the range in words.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("field `{field}` = {value}: allowed {allowed}")]
pub struct ParamError {
    /// Field name, dotted from the top of the file once the scenario has added its section.
    pub field: String,
    /// The offending value.
    pub value: f64,
    /// The allowed range, in words.
    pub allowed: &'static str,
}

impl ParamError {
    /// An error for `field` holding `value`, which should satisfy `allowed`.
    pub fn new(field: impl Into<String>, value: f64, allowed: &'static str) -> Self {
        Self {
            field: field.into(),
            value,
            allowed,
        }
    }

    /// The same error with `section.` put before its field (the scenario adds the section
    /// the field was read from).
    pub fn in_section(mut self, section: &str) -> Self {
        self.field = format!("{section}.{}", self.field);
        self
    }
}

/// Checks that `value` is finite and strictly positive.
pub fn check_positive(field: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(field, value, "> 0 and finite"))
    }
}

/// Checks that `value` is finite and not negative.
pub fn check_nonnegative(field: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(field, value, ">= 0 and finite"))
    }
}
