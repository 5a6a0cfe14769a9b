//! The checks and the preparation of an update's inputs: the held pairs (refused
//! when out of range, repeated or non-finite) and the cloud (refused above the hard
//! limit, non-finite points dropped, strided down to the soft limit).

use nalgebra::{Point3, Vector3};

use crate::config::TrackerConfig;
use crate::error::TrackError;
use crate::event::TrackEvent;

/// Checks `held` against a chain of `n` nodes and copies it into `out`.
pub(crate) fn check_held(
    held: &[(usize, Point3<f64>)],
    n: usize,
    out: &mut Vec<(usize, Vector3<f64>)>,
) -> Result<(), TrackError> {
    if held.len() > n {
        return Err(TrackError::Length {
            field: "held",
            got: held.len(),
            rule: "must not exceed the number of nodes",
        });
    }
    for (index, &(node, p)) in held.iter().enumerate() {
        if node >= n {
            return Err(TrackError::HeldOutOfRange {
                index,
                node,
                n_nodes: n,
            });
        }
        if let Some(&value) = p.coords.iter().find(|c| !c.is_finite()) {
            return Err(TrackError::NonFinite {
                field: "held",
                index,
                value,
            });
        }
        if held[..index].iter().any(|&(other, _)| other == node) {
            return Err(TrackError::HeldTwice { index, node });
        }
    }
    out.clear();
    out.extend(held.iter().map(|&(i, p)| (i, p.coords)));
    Ok(())
}

/// Refuses a cloud above the hard limit, before anything sized by it exists.
pub(crate) fn check_size(cloud: &[[f64; 3]], config: &TrackerConfig) -> Result<(), TrackError> {
    if cloud.len() > config.max_input_points {
        return Err(TrackError::CloudTooLarge {
            len: cloud.len(),
            limit: config.max_input_points,
        });
    }
    Ok(())
}

/// Copies the finite points of `cloud` into `out`, every `stride`-th one when
/// there are more than `max_points`, reporting drops and subsampling in `events`.
pub(crate) fn gather(
    cloud: &[[f64; 3]],
    max_points: usize,
    out: &mut Vec<Vector3<f64>>,
    events: &mut Vec<TrackEvent>,
) {
    let finite = |p: &[f64; 3]| p.iter().all(|c| c.is_finite());
    let count = cloud.iter().filter(|p| finite(p)).count();
    if let Some(first_index) = cloud.iter().position(|p| !finite(p)) {
        events.push(TrackEvent::DroppedNonFinite {
            count: cloud.len() - count,
            first_index,
        });
    }
    let stride = count.div_ceil(max_points).max(1);
    out.clear();
    out.reserve(count.div_ceil(stride));
    out.extend(
        cloud
            .iter()
            .filter(|p| finite(p))
            .step_by(stride)
            .map(|p| Vector3::from(*p)),
    );
    if stride > 1 {
        events.push(TrackEvent::Subsampled {
            from: count,
            to: out.len(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gather_drops_non_finite_points_and_strides_to_the_soft_limit() {
        let mut cloud: Vec<[f64; 3]> = (0..1000).map(|i| [f64::from(i), 0.0, 0.0]).collect();
        cloud[7][1] = f64::NAN;
        cloud[9][2] = f64::INFINITY;
        let (mut out, mut events) = (Vec::new(), Vec::new());
        gather(&cloud, 300, &mut out, &mut events);
        assert_eq!(
            events,
            vec![
                TrackEvent::DroppedNonFinite {
                    count: 2,
                    first_index: 7
                },
                TrackEvent::Subsampled { from: 998, to: 250 }
            ]
        );
        assert!(out.len() <= 300 && out.iter().all(|p| p.x.is_finite() && p.y == 0.0));
    }
}
