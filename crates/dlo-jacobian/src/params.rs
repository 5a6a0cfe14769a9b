//! Validation helpers for the configuration structs.

use crate::error::JacobianError;
use crate::estimator::DofScales;

/// `value` must be finite and inside the interval; `rule` says which.
pub(crate) fn check_f64(
    field: &'static str,
    value: f64,
    ok: impl Fn(f64) -> bool,
    rule: &'static str,
) -> Result<(), JacobianError> {
    if value.is_finite() && ok(value) {
        Ok(())
    } else {
        Err(JacobianError::InvalidParameter {
            field,
            value: value.to_string(),
            rule,
        })
    }
}

/// `value` must be at least `min`.
pub(crate) fn check_at_least(
    field: &'static str,
    value: u64,
    min: u64,
    rule: &'static str,
) -> Result<(), JacobianError> {
    if value >= min {
        Ok(())
    } else {
        Err(JacobianError::InvalidParameter {
            field,
            value: value.to_string(),
            rule,
        })
    }
}

/// The per-DOF scales for `m` DOF: unit when `None`, else validated and checked
/// for length.
pub(crate) fn resolve_scales(
    scales: &Option<DofScales>,
    m: usize,
) -> Result<Vec<f64>, JacobianError> {
    match scales {
        None => Ok(vec![1.0; m]),
        Some(s) => {
            // Re-validate: a deserialised value did not go through DofScales::new.
            let s = DofScales::new(s.as_slice().to_vec())?;
            if s.len() != m {
                return Err(JacobianError::DimensionMismatch {
                    field: "scales",
                    expected: m,
                    got: s.len(),
                });
            }
            Ok(s.as_slice().to_vec())
        }
    }
}

/// `m` and `d` must be at least 1.
pub(crate) fn check_dims(m: usize, d: usize) -> Result<(), JacobianError> {
    for (field, value) in [("m", m), ("d", d)] {
        if value == 0 {
            return Err(JacobianError::InvalidParameter {
                field,
                value: value.to_string(),
                rule: "must be at least 1",
            });
        }
    }
    let entries = m.saturating_mul(d);
    if entries > MAX_MODEL_ENTRIES {
        return Err(JacobianError::TooLarge {
            field: "d",
            value: d,
            limit: MAX_MODEL_ENTRIES / m,
            cost: format!(
                "a d x m model of {m} DOF would hold {entries} entries ({}), and an \
                 estimator keeps several",
                crate::window::bytes_text(entries.saturating_mul(8))
            ),
        });
    }
    Ok(())
}

/// The most entries `m * d` of one model matrix (`G` or `A`): 2^24, 128 MiB of
/// `f64`. Every estimator keeps a few such matrices, so this bounds its memory.
pub const MAX_MODEL_ENTRIES: usize = 1 << 24;

/// The rcond of a Gram-route solve: in `[1.5e-8, 1)`.
pub(crate) fn check_rcond(field: &'static str, value: f64) -> Result<(), JacobianError> {
    check_f64(
        field,
        value,
        |v| (crate::linalg::GRAM_RCOND_FLOOR..1.0).contains(&v),
        "must be in [1.5e-8, 1): the Gram route cannot resolve singular values below sqrt(eps) * sigma_max",
    )
}
