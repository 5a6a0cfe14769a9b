//! The error type of every fallible operation in this crate.

/// What went wrong in a window or an estimator.
///
/// Every variant names the field or stage, the offending value and the rule it broke,
/// so a message can be shown to a user as it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JacobianError {
    /// A configuration parameter broke its rule.
    #[error("invalid parameter `{field}` = {value}: {rule}")]
    InvalidParameter {
        /// The parameter's name, as in the config struct.
        field: &'static str,
        /// The value that was given, formatted.
        value: String,
        /// The rule it broke, e.g. "must be > 0".
        rule: &'static str,
    },
    /// A slice or matrix had the wrong length.
    #[error("dimension mismatch for `{field}`: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which input.
        field: &'static str,
        /// The length the window or estimator was built for.
        expected: usize,
        /// The length that was given.
        got: usize,
    },
    /// An input held NaN or an infinity.
    #[error("non-finite value in `{field}` at index {index}: {value}")]
    NonFinite {
        /// Which input.
        field: &'static str,
        /// Position of the first non-finite entry.
        index: usize,
        /// The entry itself.
        value: f64,
    },
    /// The window holds fewer samples than the estimator needs.
    #[error("not enough samples to fit: have {have}, need at least {need}")]
    TooFewSamples {
        /// Samples in the window.
        have: usize,
        /// Samples required.
        need: usize,
    },
    /// The data do not determine the model: too few independent directions.
    #[error(
        "rank-deficient data: numerical rank {rank} < required {required} (condition number {condition:.3e})"
    )]
    RankDeficient {
        /// Numerical rank found.
        rank: usize,
        /// Rank the estimator requires.
        required: usize,
        /// Condition number of the data (may be infinite).
        condition: f64,
    },
    /// A size would cost more memory or time than the crate allows (see
    /// [`MAX_MODEL_ENTRIES`](crate::MAX_MODEL_ENTRIES) and
    /// [`InverseLeastSquares::MAX_D`](crate::InverseLeastSquares::MAX_D)), or an
    /// allocation for it failed.
    #[error("`{field}` = {value} is too large: {cost}; the limit is {limit}")]
    TooLarge {
        /// The size, e.g. `d` or `capacity`.
        field: &'static str,
        /// The value given.
        value: usize,
        /// The largest value allowed (for the other sizes given).
        limit: usize,
        /// What the value would cost.
        cost: String,
    },
    /// A factorisation or update produced a non-finite result.
    #[error("numerical failure in {stage}: {detail}")]
    Numerical {
        /// Where it happened.
        stage: &'static str,
        /// What was seen.
        detail: String,
    },
}

/// Checks that `values` has length `expected` and only finite entries.
pub(crate) fn check_vector(
    field: &'static str,
    values: &[f64],
    expected: usize,
) -> Result<(), JacobianError> {
    if values.len() != expected {
        return Err(JacobianError::DimensionMismatch {
            field,
            expected,
            got: values.len(),
        });
    }
    // A branch-free pass first (it vectorises; this runs on every push), the
    // search for the offending index only when there is one.
    let any_bad = values.iter().fold(false, |bad, v| bad | !v.is_finite());
    if any_bad
        && let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite())
    {
        return Err(JacobianError::NonFinite {
            field,
            index,
            value,
        });
    }
    Ok(())
}

/// Checks a sample given to [`Estimator::observe`](crate::Estimator::observe) and, when
/// given, the sample it evicts: lengths `m` and `d`, finite entries.
pub(crate) fn check_samples(
    pushed: crate::Sample<'_>,
    evicted: Option<crate::Sample<'_>>,
    m: usize,
    d: usize,
) -> Result<(), JacobianError> {
    check_vector("dr", pushed.dr, m)?;
    check_vector("dc", pushed.dc, d)?;
    if let Some(e) = evicted {
        check_vector("evicted.dr", e.dr, m)?;
        check_vector("evicted.dc", e.dc, d)?;
    }
    Ok(())
}

/// Checks that `window` was built for `(m, d)`.
pub(crate) fn check_window(
    window: &crate::SampleWindow,
    m: usize,
    d: usize,
) -> Result<(), JacobianError> {
    if window.m() != m {
        return Err(JacobianError::DimensionMismatch {
            field: "window.m",
            expected: m,
            got: window.m(),
        });
    }
    if window.d() != d {
        return Err(JacobianError::DimensionMismatch {
            field: "window.d",
            expected: d,
            got: window.d(),
        });
    }
    Ok(())
}
