//! Persistent excitation of the initial motions (`PlannerConfig::excitation`): a
//! single straight initial path leaves the forward fit rank-deficient; the dither
//! makes it full rank while still reaching every waypoint.

use crate::common;

use common::{Linear, MapPlant, TestLs};
use dlo_jacobian::{
    DofScales, Estimator, EstimatorConfig, ForwardLeastSquares, ForwardLsConfig, JacobianError,
};
use dlo_planner::{
    ConfigError, DofLimit, EstimatorStage, Event, Excitation, Failure, Goal, Planner,
    PlannerConfig, SampleRecord, Stage, Trace,
};
use nalgebra::DMatrix;

const M: usize = 4;
const NT: usize = 6;
const D: usize = 3 * NT;

/// Task-A-like setup: (x, y, z, yaw) from (0, 0, 30, 0) along ONE straight segment.
const R0: [f64; 4] = [0.0, 0.0, 30.0, 0.0];
const WAYPOINT: [f64; 4] = [20.0, 20.0, 30.0, 0.8];
const R_GOAL: [f64; 4] = [35.0, 5.0, 28.0, 2.0];
const AMPLITUDE: [f64; 4] = [2.0, 2.0, 2.0, 0.05];

fn task(lin: &Linear, excitation: Option<Excitation>) -> PlannerConfig {
    let goal = Goal::new(lin.eval(&R_GOAL), 1e-4);
    let mut config = PlannerConfig::new(
        vec![goal],
        vec![vec![WAYPOINT.to_vec()]],
        common::THESIS_STEPS,
    );
    config.sample_increment = 0.25;
    config.excitation = excitation;
    config
}

fn forward_ls() -> Box<dyn Estimator> {
    Box::new(ForwardLeastSquares::new(M, D, ForwardLsConfig::default()).unwrap())
}

fn initial_fit(trace: &Trace) -> Option<&dlo_jacobian::FitReport> {
    trace
        .refits()
        .find(|(_, goal, _)| goal.is_none())
        .map(|(_, _, r)| r)
}

fn initial_samples(trace: &Trace) -> Vec<&SampleRecord> {
    trace
        .samples
        .iter()
        .filter(|s| matches!(s.stage, Stage::InitialMotion { .. }))
        .collect()
}

/// Numerical rank of the initial samples' `dR` (relative cut 1e-7).
fn initial_rank(trace: &Trace) -> usize {
    let rows = initial_samples(trace);
    let r = DMatrix::from_fn(rows.len(), M, |i, j| rows[i].dr[j]);
    let sv = r.singular_values();
    sv.iter().filter(|&&s| s > 1e-7 * sv.max()).count()
}

fn scaled(v: &[f64], scales: &[f64]) -> f64 {
    v.iter()
        .zip(scales)
        .map(|(x, s)| (x / s) * (x / s))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn a_straight_initial_path_is_rank_deficient_without_excitation() {
    let lin = Linear::random(M, NT, 101);
    for (name, estimator) in [
        ("forward-ls", forward_ls()),
        ("test-forward-ls", TestLs::boxed(M, D)),
    ] {
        let planner = Planner::new(task(&lin, None), estimator).unwrap();
        let outcome = planner.run(&mut lin.plant(R0.to_vec()));
        let trace = &outcome.trace;
        assert!(trace.excitation.is_none());
        assert!(
            !trace
                .events
                .iter()
                .any(|e| matches!(e, Event::ExcitedSegment { .. }))
        );
        assert_eq!(initial_rank(trace), 1, "{name}");
        match &outcome.result {
            Err(Failure::Estimator { stage, detail, .. }) => {
                assert_eq!(*stage, EstimatorStage::InitialFit, "{name}");
                assert!(
                    detail.contains("rank-deficient") && detail.contains("rank 1 < required 4"),
                    "{name}: {detail}"
                );
            }
            other => panic!("{name}: {other:?}"),
        }
        assert!(trace.events.iter().any(|e| matches!(
            e,
            Event::RefitFailed {
                goal: None,
                kept_previous: false,
                ..
            }
        )));
    }
}

#[test]
fn the_real_forward_ls_refuses_the_straight_window_directly() {
    // The same statement at the estimator level: the window of the straight run.
    let lin = Linear::random(M, NT, 101);
    let planner = Planner::new(task(&lin, None), TestLs::boxed(M, D)).unwrap();
    let outcome = planner.run(&mut lin.plant(R0.to_vec()));
    let mut window = dlo_jacobian::SampleWindow::new(M, D, 2000).unwrap();
    let mut est = ForwardLeastSquares::new(M, D, ForwardLsConfig::default()).unwrap();
    let mut prev_c = lin.eval(&R0);
    for s in initial_samples(&outcome.trace) {
        let c = lin.eval(&s.r);
        let dc: Vec<f64> = c.iter().zip(&prev_c).map(|(a, b)| a - b).collect();
        dlo_jacobian::record(&mut window, &mut est, &s.dr, &dc).unwrap();
        prev_c = c;
    }
    match est.refit(&window) {
        Err(JacobianError::RankDeficient { rank, required, .. }) => {
            assert_eq!((rank, required), (1, 4));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn inverse_ls_learns_only_the_initial_direction_without_excitation() {
    let lin = Linear::random(M, NT, 102);
    let rank_of_g = |excitation| {
        let mut config = task(&lin, excitation);
        config.max_samples_per_goal = 1;
        let estimator = EstimatorConfig::default().build(M, D).unwrap();
        let planner = Planner::new(config, estimator).unwrap();
        let outcome = planner.run(&mut lin.plant(R0.to_vec()));
        let g = outcome.estimator.inverse().expect("a model").clone();
        let sv = g.singular_values();
        sv.iter().filter(|&&s| s > 1e-6 * sv.max()).count()
    };
    assert_eq!(rank_of_g(None), 1);
    assert_eq!(rank_of_g(Some(Excitation::new(AMPLITUDE))), M);
}

#[test]
fn with_excitation_the_initial_fit_has_full_rank_and_the_goal_is_reached() {
    let lin = Linear::random(M, NT, 101);
    for (name, estimator) in [
        ("forward-ls", forward_ls()),
        ("test-forward-ls", TestLs::boxed(M, D)),
    ] {
        let config = task(&lin, Some(Excitation::new(AMPLITUDE)));
        let planner = Planner::new(config, estimator).unwrap();
        let mut plant = lin.plant(R0.to_vec());
        let outcome = planner.run(&mut plant);
        assert!(outcome.is_done(), "{name}: {:?}", outcome.result);
        let trace = &outcome.trace;
        assert_eq!(trace.excitation, Some(Excitation::new(AMPLITUDE)));
        assert_eq!(initial_rank(trace), M, "{name}");
        let report = initial_fit(trace).expect("an initial fit");
        assert_eq!(report.rank, M, "{name}");
        for (a, b) in plant.r.iter().zip(&R_GOAL) {
            assert!((a - b).abs() < 0.05, "{name}: {:?}", plant.r);
        }
        // Only the initial motions are dithered: tracking decisions are unchanged.
        let excited: Vec<_> = trace
            .events
            .iter()
            .filter_map(|e| match e {
                Event::ExcitedSegment {
                    increments,
                    half_cycles,
                    ..
                } => Some((*increments, half_cycles.clone())),
                _ => None,
            })
            .collect();
        assert_eq!(excited.len(), 1);
        assert_eq!(excited[0].1, vec![3, 5, 7, 11]);
        assert_eq!(initial_samples(trace).len(), excited[0].0);
    }
}

#[test]
fn dithered_motion_reaches_waypoints_exactly_within_the_increment_and_the_limits() {
    // Two paths, three segments; yaw is scaled (0.1 rad counts as 1), z is limited to
    // [29, 31] while its dither would swing +-2 around 30.
    let lin = Linear::random(M, NT, 103);
    let paths = vec![
        vec![vec![10.0, 0.0, 30.0, 0.3], vec![10.0, 12.0, 30.5, 0.3]],
        vec![vec![0.0, 5.0, 30.0, -0.2]],
    ];
    let scales = [1.0, 1.0, 1.0, 0.1];
    let si = 0.2;
    let goal = Goal::new(lin.eval(&[3.0, 4.0, 30.0, 0.1]), 1e-6);
    let mut config = PlannerConfig::new(vec![goal], paths.clone(), common::THESIS_STEPS);
    config.sample_increment = si;
    config.dof_scales = Some(DofScales::new(scales.to_vec()).unwrap());
    config.limits = vec![None, None, Some(DofLimit::new(29.0, 31.0)), None];
    config.excitation = Some(Excitation::new([1.5, 1.0, 2.0, 0.05]));
    let planner = Planner::new(config, TestLs::boxed(M, D)).unwrap();
    let outcome = planner.run(&mut lin.plant(R0.to_vec()));
    assert!(outcome.is_done(), "{:?}", outcome.result);
    let trace = &outcome.trace;

    // Every waypoint is reached exactly.
    let reached: Vec<_> = trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::WaypointReached {
                sample,
                path,
                waypoint,
                error,
            } => Some((*sample, *path, *waypoint, *error)),
            _ => None,
        })
        .collect();
    assert_eq!(reached.len(), 3);
    for &(sample, path, waypoint, error) in &reached {
        assert!(error <= 1e-9, "{path}/{waypoint}: {error}");
        let r = &trace.samples[sample - 1].r;
        for (a, b) in r.iter().zip(&paths[path][waypoint]) {
            assert!((a - b).abs() <= 1e-9, "{path}/{waypoint}: {r:?}");
        }
    }
    // One excited segment per waypoint, each executed in exactly its increments.
    let excited: Vec<_> = trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::ExcitedSegment {
                sample, increments, ..
            } => Some((*sample, *increments)),
            _ => None,
        })
        .collect();
    assert_eq!(excited.len(), 3);
    for (&(start, increments), &(end, ..)) in excited.iter().zip(&reached) {
        assert_eq!(end - start, increments);
    }
    // No increment exceeds sample_increment (scaled), initial or tracking.
    for s in &trace.samples {
        let n = scaled(&s.commanded, &scales);
        assert!(n <= si * (1.0 + 1e-12), "sample {}: {n}", s.index);
    }
    // Limits hold, and the dither of z was clamped (and recorded as such).
    for s in &trace.samples {
        assert!((29.0..=31.0).contains(&s.r[2]), "z = {}", s.r[2]);
    }
    let initial = initial_samples(trace);
    assert!(initial.iter().any(|s| s.clamped == vec![2]));
    assert!(
        initial
            .iter()
            .all(|s| s.clamped.is_empty() || s.clamped == vec![2])
    );
    // On a faithful plant the grippers follow the documented reference exactly:
    // p_j(s) = A_j + s (B_j - A_j) + a_j sin(pi n_j s), projected onto the limits.
    let first = &initial[..excited[0].1];
    let n = match &trace.events[0] {
        Event::ExcitedSegment { half_cycles, .. } => half_cycles.clone(),
        other => panic!("{other:?}"),
    };
    assert_eq!(n, vec![3, 5, 7, 11]);
    let amplitude = [1.5, 1.0, 2.0, 0.05];
    for (k, sample) in first.iter().enumerate() {
        let s = (k + 1) as f64 / first.len() as f64;
        for j in 0..M {
            let nominal = R0[j]
                + s * (paths[0][0][j] - R0[j])
                + amplitude[j] * (std::f64::consts::PI * f64::from(n[j]) * s).sin();
            let expected = if j == 2 {
                nominal.clamp(29.0, 31.0)
            } else {
                nominal
            };
            assert!(
                (sample.r[j] - expected).abs() <= 1e-9,
                "sample {k}, DOF {j}: {} vs {expected}",
                sample.r[j]
            );
        }
    }
    // The dither is really there: on the first segment (straight line from R0 along
    // x and yaw), y deviates from the line by about its amplitude.
    let y_dev = first.iter().map(|s| s.r[1].abs()).fold(0.0, f64::max);
    assert!((y_dev - 1.0).abs() < 0.01, "{y_dev}");
    assert_eq!(initial_rank(trace), M);
    assert_eq!(initial_fit(trace).unwrap().rank, M);
}

#[test]
fn a_partial_plant_follows_the_dither_closed_loop() {
    // The plant executes 60 % of each command: the planner aims at the next reference
    // point from the observed configuration, so it still follows the dithered path and
    // ends near each waypoint.
    let lin = Linear::random(M, NT, 104);
    let config = task(&lin, Some(Excitation::new(AMPLITUDE)));
    let si = config.sample_increment;
    let planner = Planner::new(config, TestLs::boxed(M, D)).unwrap();
    let mut plant = lin.plant(R0.to_vec());
    plant.gain = 0.6;
    let outcome = planner.run(&mut plant);
    assert!(outcome.is_done(), "{:?}", outcome.result);
    let trace = &outcome.trace;
    for s in &trace.samples {
        assert!(scaled(&s.commanded, &[1.0; M]) <= si * (1.0 + 1e-12));
        for k in 0..M {
            assert!((s.dr[k] - 0.6 * s.commanded[k]).abs() < 1e-12);
        }
    }
    let error = trace
        .events
        .iter()
        .find_map(|e| match e {
            Event::WaypointReached { error, .. } => Some(*error),
            _ => None,
        })
        .unwrap();
    assert!(error < si, "{error}");
    // The executed path still carries the dither: y swings away from the line
    // x = y (the straight segment) by a good part of its amplitude.
    let dev = initial_samples(trace)
        .iter()
        .map(|s| (s.r[1] - s.r[0]).abs() / 2f64.sqrt())
        .fold(0.0, f64::max);
    assert!(dev > 1.0, "{dev}");
    assert_eq!(initial_fit(trace).unwrap().rank, M);
    assert!((outcome.estimator.forward().unwrap() - &lin.j).norm() < 1e-8);
}

#[test]
fn short_and_repeated_segments_are_driven_straight() {
    let lin = Linear::random(M, NT, 105);
    let mut config = task(&lin, Some(Excitation::new(AMPLITUDE)));
    // The first waypoint is the start itself; the third repeats the second.
    config.initial_paths = vec![vec![R0.to_vec(), WAYPOINT.to_vec(), WAYPOINT.to_vec()]];
    let planner = Planner::new(config, TestLs::boxed(M, D)).unwrap();
    let outcome = planner.run(&mut lin.plant(R0.to_vec()));
    assert!(outcome.is_done(), "{:?}", outcome.result);
    let excited: Vec<_> = outcome
        .trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::ExcitedSegment { waypoint, .. } => Some(*waypoint),
            _ => None,
        })
        .collect();
    assert_eq!(excited, vec![1]);
}

#[test]
fn explicit_half_cycles_are_used_and_capped() {
    let lin = Linear::random(M, NT, 106);
    let half_cycles = |excitation: Excitation, si: f64| {
        let mut config = task(&lin, Some(excitation));
        config.sample_increment = si;
        let planner = Planner::new(config, TestLs::boxed(M, D)).unwrap();
        let outcome = planner.run(&mut lin.plant(R0.to_vec()));
        outcome
            .trace
            .events
            .iter()
            .find_map(|e| match e {
                Event::ExcitedSegment {
                    increments,
                    half_cycles,
                    ..
                } => Some((*increments, half_cycles.clone())),
                _ => None,
            })
            .unwrap()
    };
    let (_, n) = half_cycles(
        Excitation::new(AMPLITUDE).with_half_cycles([2, 4, 6, 8]),
        0.25,
    );
    assert_eq!(n, vec![2, 4, 6, 8]);
    // Tiny amplitudes at a coarse increment: ~ 30 increments, so at most 3 half cycles.
    let (increments, n) = half_cycles(Excitation::new([1e-3, 1e-3, 1e-3, 1e-4]), 1.0);
    assert!(increments < 40, "{increments}");
    assert!(
        n.iter().all(|&k| k as usize <= (increments / 10).max(1)),
        "{n:?}"
    );
}

#[test]
fn bad_excitations_are_refused_with_field_value_and_rule() {
    let lin = Linear::random(M, NT, 107);
    let cases: Vec<(Excitation, &[&str])> = vec![
        (
            Excitation::new([1.0, 1.0, 1.0]),
            &["excitation.amplitude", "expected 4, got 3"],
        ),
        (
            Excitation::new([1.0, -0.5, 0.0, 0.0]),
            &["excitation.amplitude[1]", "-0.5", "finite and >= 0"],
        ),
        (
            Excitation::new([1.0, 1.0, f64::NAN, 0.0]),
            &["excitation.amplitude[2]", "NaN", "finite"],
        ),
        (
            Excitation::new([f64::INFINITY, 1.0, 1.0, 0.0]),
            &["excitation.amplitude[0]", "inf", "finite"],
        ),
        (
            Excitation::new([0.0; 4]),
            &[
                "excitation.amplitude",
                "[0.0, 0.0, 0.0, 0.0]",
                "at least one",
            ],
        ),
        (
            Excitation::new(AMPLITUDE).with_half_cycles([3, 5]),
            &["excitation.half_cycles", "expected 4, got 2"],
        ),
        (
            Excitation::new(AMPLITUDE).with_half_cycles([3, 0, 5, 7]),
            &["excitation.half_cycles[1]", "= 0", "at least 1"],
        ),
    ];
    for (excitation, expected) in cases {
        let err = Planner::new(task(&lin, Some(excitation.clone())), TestLs::boxed(M, D))
            .expect_err("must be refused");
        let msg = err.to_string();
        for part in expected {
            assert!(msg.contains(part), "{excitation:?}: `{msg}` lacks `{part}`");
        }
        assert!(matches!(
            err,
            ConfigError::InvalidParameter { .. } | ConfigError::DimensionMismatch { .. }
        ));
    }
}

#[test]
fn excited_runs_give_bit_identical_traces() {
    let run = || {
        let lin = Linear::random(M, NT, 108);
        let mut config = task(&lin, Some(Excitation::new(AMPLITUDE)));
        config.t_max = 50;
        config.n_max = 300;
        let planner = Planner::new(config, TestLs::boxed(M, D)).unwrap();
        let mut plant: MapPlant = lin.plant(R0.to_vec());
        plant.gain = 0.8;
        let outcome = planner.run(&mut plant);
        assert!(outcome.is_done(), "{:?}", outcome.result);
        outcome.trace
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    let bits = |t: &Trace| -> Vec<u64> {
        t.samples
            .iter()
            .flat_map(|s| s.commanded.iter().chain(&s.r).map(|v| v.to_bits()))
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
}

#[test]
fn configs_and_traces_without_the_field_still_deserialize() {
    let lin = Linear::random(M, NT, 109);
    let config = task(&lin, Some(Excitation::new(AMPLITUDE)));
    let json = serde_json::to_value(&config).unwrap();
    let back: PlannerConfig = serde_json::from_value(json.clone()).unwrap();
    assert_eq!(back.excitation, config.excitation);
    let mut old = json;
    old.as_object_mut().unwrap().remove("excitation");
    let back: PlannerConfig = serde_json::from_value(old).unwrap();
    assert_eq!(back.excitation, None);
    // half_cycles may be left out of an excitation.
    let e: Excitation = serde_json::from_str(r#"{"amplitude": [1.0, 0.0]}"#).unwrap();
    assert_eq!(e, Excitation::new([1.0, 0.0]));
    assert_eq!(e.requested_half_cycles(), vec![3, 5]);
    let mut trace = serde_json::to_value(Trace::default()).unwrap();
    trace.as_object_mut().unwrap().remove("excitation");
    let back: Trace = serde_json::from_value(trace).unwrap();
    assert_eq!(back.excitation, None);
}
