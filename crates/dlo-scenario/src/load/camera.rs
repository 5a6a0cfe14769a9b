//! The rules of `camera: CameraSpec(..)`: a pose that looks somewhere, an image of
//! bounded size, and sensor errors that are probabilities and finite lengths.

use super::{finite, invalid, positive};
use crate::error::ScenarioError;
use crate::limits;
use crate::spec::{CameraSpec, Scenario};

/// Checks `s.camera`, and that it is not given with the tracker model `noise`.
///
/// # Errors
/// [`ScenarioError::Invalid`] naming the first broken rule.
pub(crate) fn validate_camera(s: &Scenario) -> Result<(), ScenarioError> {
    let Some(c) = &s.camera else {
        return Ok(());
    };
    if s.noise.is_some() {
        return Err(invalid(
            "camera",
            "a camera and `noise`",
            "the camera and the tracker model `noise` are two ways to observe the cable: give one",
        ));
    }
    validate_spec(c)
}

/// The camera's own rules (also for one given in place of the scenario's).
pub(crate) fn validate_spec(c: &CameraSpec) -> Result<(), ScenarioError> {
    for (k, (e, t)) in c.eye.iter().zip(&c.target).enumerate() {
        finite(&format!("camera.eye[{k}]"), *e)?;
        finite(&format!("camera.target[{k}]"), *t)?;
        limits::magnitude(&format!("camera.eye[{k}]"), *e)?;
        limits::magnitude(&format!("camera.target[{k}]"), *t)?;
    }
    if c.eye == c.target {
        return Err(invalid(
            "camera.target",
            format!("{:?}", c.target),
            "must differ from camera.eye (the camera must look somewhere)",
        ));
    }
    for (field, v) in [("camera.width", c.width), ("camera.height", c.height)] {
        if !(1..=CameraSpec::MAX_PIXELS_SIDE).contains(&v) {
            return Err(invalid(
                field,
                v,
                format!("must be in 1..={}", CameraSpec::MAX_PIXELS_SIDE),
            ));
        }
    }
    positive("camera.fx", c.fx)?;
    positive("camera.fy", c.fy)?;
    positive("camera.units_per_metre", c.units_per_metre)?;
    limits::magnitude("camera.fx", c.fx)?;
    limits::magnitude("camera.fy", c.fy)?;
    limits::magnitude("camera.units_per_metre", c.units_per_metre)?;
    if !(1..=limits::MAX_SAMPLES).contains(&c.every) {
        return Err(invalid(
            "camera.every",
            c.every,
            format!("must be in 1..={}", limits::MAX_SAMPLES),
        ));
    }
    validate_errors(c)
}

/// The sensor errors: finite non-negative noise, probabilities.
fn validate_errors(c: &CameraSpec) -> Result<(), ScenarioError> {
    for (k, v) in c.depth_noise.iter().enumerate() {
        let field = format!("camera.depth_noise[{k}]");
        if !(v.is_finite() && *v >= 0.0) {
            return Err(invalid(field, v, "must be finite and >= 0"));
        }
        limits::magnitude(&field, *v)?;
    }
    if !(0.0..=1.0).contains(&c.stray_fraction) {
        return Err(invalid(
            "camera.stray_fraction",
            c.stray_fraction,
            "must lie in [0, 1]",
        ));
    }
    if !(0.0..1.0).contains(&c.dropout) {
        return Err(invalid(
            "camera.dropout",
            c.dropout,
            "must lie in [0, 1) (some pixel must give a point)",
        ));
    }
    Ok(())
}
