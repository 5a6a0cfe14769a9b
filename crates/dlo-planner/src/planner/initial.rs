//! The planner's initial motions (Algorithm 2, line 1): straight or dithered
//! segments to each waypoint of each path, in samples of at most the sample
//! increment, then the start of tracking.

use nalgebra::DVector;
use tracing::{debug, info};

use super::{Command, Phase, Planner, Segment};
use crate::excitation::{Dither, project};
use crate::trace::Event;

impl Planner {
    /// One step of the initial motion to waypoint `waypoint` of path `path` from the
    /// observed `r`: the next increment, or (`None`) the waypoint reached and the
    /// phase moved on to the next waypoint, path or goal 0.
    pub(super) fn initial_motion(
        &mut self,
        path: usize,
        waypoint: usize,
        r: &DVector<f64>,
        current: f64,
    ) -> Option<Command> {
        let mut seg = match self.segment.take() {
            Some(seg) => seg,
            None => self.start_segment(path, waypoint, r),
        };
        if seg.remaining > 0 {
            let (mut inc, projected) = match &seg.dither {
                None => ((&seg.target - r) / seg.remaining as f64, Vec::new()),
                Some(dither) => {
                    // Aim at the next reference point from where the
                    // grippers are (closed loop), inside the limits.
                    let k = dither.increments - seg.remaining + 1;
                    let mut p = dither.reference(k);
                    let projected = project(&mut p, &self.config.limits);
                    (p - r, projected)
                }
            };
            seg.remaining -= 1;
            self.segment = Some(seg);
            let norm = self.scaled_norm(&inc);
            if norm > self.config.sample_increment {
                inc *= self.config.sample_increment / norm;
            }
            return Some(self.emit(inc, r, current, projected));
        }
        let error = self.scaled_norm(&(&seg.target - r));
        debug!(path, waypoint, error, "initial waypoint reached");
        self.trace.push_event(Event::WaypointReached {
            sample: self.samples_total,
            path,
            waypoint,
            error,
        });
        let paths = &self.config.initial_paths;
        if waypoint + 1 < paths[path].len() {
            self.phase = Phase::InitialMotion {
                path,
                waypoint: waypoint + 1,
            };
        } else if path + 1 < paths.len() {
            self.phase = Phase::InitialMotion {
                path: path + 1,
                waypoint: 0,
            };
        } else {
            info!(
                samples = self.samples_total,
                mse = current,
                "initial motions done"
            );
            self.trace.push_event(Event::InitialMotionDone {
                sample: self.samples_total,
                mse: current,
            });
            self.phase = Phase::Tracking { goal: 0 };
        }
        None
    }

    /// Plans the segment from the observed `r` to initial waypoint `waypoint` of
    /// path `path`: dithered if an excitation is configured and the segment is long
    /// enough, else straight.
    fn start_segment(&mut self, path: usize, waypoint: usize, r: &DVector<f64>) -> Segment {
        let target = DVector::from_column_slice(&self.config.initial_paths[path][waypoint]);
        let dither = self.config.excitation.as_ref().and_then(|e| {
            Dither::plan(
                r,
                &target,
                e,
                &self.scales,
                self.config.sample_increment,
                self.config.max_samples_total.saturating_add(1),
            )
        });
        let remaining = match &dither {
            Some(d) => {
                debug!(
                    path,
                    waypoint,
                    increments = d.increments,
                    half_cycles = ?d.half_cycles,
                    straight_length = d.straight_length,
                    "dithered initial segment"
                );
                self.trace.push_event(Event::ExcitedSegment {
                    sample: self.samples_total,
                    path,
                    waypoint,
                    increments: d.increments,
                    half_cycles: d.half_cycles.clone(),
                    straight_length: d.straight_length,
                });
                d.increments
            }
            None => {
                let length = self.scaled_norm(&(&target - r));
                (length / self.config.sample_increment).ceil() as usize
            }
        };
        Segment {
            target,
            remaining,
            dither,
        }
    }
}
