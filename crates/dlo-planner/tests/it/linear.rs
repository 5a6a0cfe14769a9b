//! The planner on synthetic linear plants `c = c0 + J r` (exact local model).

use crate::common;

use common::{Linear, TestLs, staircase};
use dlo_planner::{
    Command, DofLimit, Event, Goal, Observation, Phase, Planner, PlannerConfig, Stage, mse,
};

fn decisions(trace: &dlo_planner::Trace) -> Vec<(f64, f64, usize)> {
    trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Decision {
                proposed_norm,
                norm,
                increments,
                ..
            } => Some((*proposed_norm, *norm, *increments)),
            _ => None,
        })
        .collect()
}

#[test]
fn one_goal_converges_in_distance_over_u_decisions() {
    let m = 4;
    let lin = Linear::random(m, 6, 1);
    let r0 = vec![0.0; m];
    let path = staircase(&r0, 2.0);
    let r_init = path.last().unwrap().clone();
    let r_goal = vec![14.0, -9.0, 6.0, 3.0];
    let dist = r_goal
        .iter()
        .zip(&r_init)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let goal = Goal::new(lin.eval(&r_goal), 1e-6);
    let mut config = PlannerConfig::new(vec![goal], vec![path], common::THESIS_STEPS);
    config.sample_increment = 0.5;
    let planner = Planner::new(config, TestLs::boxed(m, 18)).unwrap();
    let mut plant = lin.plant(r0);
    let outcome = planner.run(&mut plant);
    assert!(outcome.is_done(), "{:?}", outcome.result);
    let trace = &outcome.trace;

    // Initial motions: 4 segments of length 2 at 0.5 per sample.
    let initial = trace
        .samples
        .iter()
        .filter(|s| matches!(s.stage, Stage::InitialMotion { .. }))
        .count();
    assert_eq!(initial, 16);

    // The exact model moves straight to the goal: ceil(dist / u) decisions, all but the
    // last at the bound u = 5.
    let dec = decisions(trace);
    let expected = (dist / 5.0).ceil() as usize;
    assert_eq!(dec.len(), expected, "dist {dist}");
    for &(proposed, norm, increments) in &dec[..dec.len() - 1] {
        assert!(proposed > 5.0);
        assert!((norm - 5.0).abs() < 1e-9);
        assert_eq!(increments, 10);
    }
    let (last_proposed, last_norm, _) = *dec.last().unwrap();
    assert!((last_norm - last_proposed).abs() < 1e-12 && last_norm <= 5.0);
    assert!((last_norm - (dist - 5.0 * (expected - 1) as f64)).abs() < 1e-6);

    let rows = trace.goal_rows();
    assert_eq!(rows.len(), 1);
    assert!(rows[0].reached);
    assert!(rows[0].final_mse.unwrap() <= 1e-6);
    assert_eq!(rows[0].start_mse, trace.mse_after_initial_motion());
    // The MSE falls monotonically along the straight line.
    let goal_mse: Vec<f64> = trace.goal_samples(0).map(|s| s.mse).collect();
    assert!(goal_mse.windows(2).all(|w| w[1] <= w[0] + 1e-12));
    for (a, b) in plant.r.iter().zip(&r_goal) {
        assert!((a - b).abs() < 1e-6);
    }
    // Every commanded increment respects sample_increment.
    for s in &trace.samples {
        let n = s.commanded.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(n <= 0.5 + 1e-12, "increment {n}");
    }
}

#[test]
fn step_by_step_protocol_and_state() {
    let m = 2;
    let lin = Linear::random(m, 3, 2);
    let mut r = vec![0.0, 0.0];
    let goal = Goal::new(lin.eval(&[3.0, 1.0]), 1e-8);
    let mut config = PlannerConfig::new(
        vec![goal],
        vec![vec![vec![1.0, 0.0], vec![1.0, 1.0]]],
        common::THESIS_STEPS,
    );
    config.sample_increment = 0.25;
    let mut planner = Planner::new(config, TestLs::boxed(m, 9)).unwrap();
    assert_eq!(
        *planner.phase(),
        Phase::InitialMotion {
            path: 0,
            waypoint: 0
        }
    );
    assert_eq!(planner.current_mse(), None);
    let mut reached = None;
    for _ in 0..1000 {
        let obs = Observation::from_slices(&lin.eval(&r), &r);
        match planner.step(&obs) {
            Command::Move { dr } => {
                r[0] += dr[0];
                r[1] += dr[1];
            }
            Command::GoalReached { goal, mse } => {
                assert_eq!(*planner.phase(), Phase::Done);
                reached = Some((goal, mse));
            }
            Command::Done => break,
            Command::Failed(f) => panic!("{f}"),
        }
        if let Phase::InitialMotion { waypoint, .. } = planner.phase() {
            assert!(*waypoint < 2);
        }
    }
    let (goal, final_mse) = reached.expect("goal reached");
    assert_eq!(goal, 0);
    assert!(final_mse <= 1e-8);
    assert_eq!(planner.current_mse(), Some(final_mse));
    // Done is sticky.
    let obs = Observation::from_slices(&lin.eval(&r), &r);
    assert_eq!(planner.step(&obs), Command::Done);
    assert_eq!(planner.current_goal(), None);
}

#[test]
fn samples_use_the_observed_configuration() {
    // The plant executes only 60 % of each command: the recorded dr is what happened.
    let m = 3;
    let lin = Linear::random(m, 4, 3);
    let r0 = vec![0.0; m];
    let goal = Goal::new(lin.eval(&[5.0, 2.0, -3.0]), 1e-6);
    let mut config =
        PlannerConfig::new(vec![goal], vec![staircase(&r0, 1.0)], common::THESIS_STEPS);
    config.sample_increment = 0.5;
    let planner = Planner::new(config, TestLs::boxed(m, 12)).unwrap();
    let mut plant = lin.plant(r0);
    plant.gain = 0.6;
    let outcome = planner.run(&mut plant);
    assert!(outcome.is_done(), "{:?}", outcome.result);
    let mut prev = vec![0.0; m];
    for s in &outcome.trace.samples {
        for k in 0..m {
            assert_eq!(s.dr[k], s.r[k] - prev[k]);
            assert!((s.dr[k] - 0.6 * s.commanded[k]).abs() < 1e-12);
        }
        prev = s.r.clone();
    }
    // The initial waypoints are approached closed-loop, so they are still reached
    // within a few increments' worth.
    assert!(
        outcome
            .trace
            .events
            .iter()
            .any(|e| matches!(e, Event::WaypointReached { .. }))
    );
    // Learned from the observed increments, the forward model is J itself (had the
    // commanded increments been recorded, it would be 0.6 J).
    let a = outcome.estimator.forward().unwrap();
    assert!((a - &lin.j).norm() < 1e-8);
}

#[test]
fn limits_clamp_the_command_and_show_in_the_trace() {
    // DOF 2 plays "z" in [15, 45]; the goal asks for z = 60, which is out of reach.
    let m = 3;
    let lin = Linear::random(m, 4, 4);
    let r0 = vec![0.0, 0.0, 30.0];
    let target = [6.0, -4.0, 60.0];
    let goal = Goal::new(lin.eval(&target), 1e-6);
    let mut config =
        PlannerConfig::new(vec![goal], vec![staircase(&r0, 1.0)], common::THESIS_STEPS);
    config.sample_increment = 0.5;
    config.limits = vec![None, None, Some(DofLimit::new(15.0, 45.0))];
    config.max_samples_per_goal = 2000;
    config.stall = Some(dlo_planner::StallConfig {
        window: 300,
        min_relative_improvement: 1e-3,
    });
    let planner = Planner::new(config, TestLs::boxed(m, 12)).unwrap();
    let mut plant = lin.plant(r0);
    let outcome = planner.run(&mut plant);
    // Unreachable: it must end with a typed failure, never go past z = 45.
    assert!(outcome.result.is_err());
    let clamped: Vec<_> = outcome
        .trace
        .samples
        .iter()
        .filter(|s| !s.clamped.is_empty())
        .collect();
    assert!(!clamped.is_empty());
    assert!(clamped.iter().all(|s| s.clamped == vec![2]));
    for s in &outcome.trace.samples {
        assert!(s.r[2] <= 45.0 + 1e-12 && s.r[2] >= 15.0, "z = {}", s.r[2]);
    }
    assert!((plant.r[2] - 45.0).abs() < 1e-9);
}

#[test]
fn limits_reject_out_of_range_waypoints() {
    let lin = Linear::random(2, 2, 5);
    let mut config = PlannerConfig::new(
        vec![Goal::new(lin.eval(&[0.0, 0.0]), 1.0)],
        vec![vec![vec![0.0, 50.0]]],
        common::THESIS_STEPS,
    );
    config.limits = vec![None, Some(DofLimit::new(15.0, 45.0))];
    let err = Planner::new(config, TestLs::boxed(2, 6)).unwrap_err();
    assert!(err.to_string().contains("initial_paths[0][0][1]"), "{err}");
}

#[test]
fn two_grippers_m12() {
    let m = 12;
    let n_t = 20;
    let lin = Linear::random(m, n_t, 6);
    let r0 = vec![0.0; m];
    let r_goal: Vec<f64> = (0..m).map(|i| ((i as f64) * 0.7).sin() * 6.0).collect();
    let goal = Goal::new(lin.eval(&r_goal), 1e-6);
    let mut config =
        PlannerConfig::new(vec![goal], vec![staircase(&r0, 1.0)], common::THESIS_STEPS);
    config.sample_increment = 0.5;
    let planner = Planner::new(config, TestLs::boxed(m, 3 * n_t)).unwrap();
    let mut plant = lin.plant(r0);
    let outcome = planner.run(&mut plant);
    assert!(outcome.is_done(), "{:?}", outcome.result);
    assert_eq!(outcome.trace.m, 12);
    assert!(outcome.trace.samples.iter().all(|s| s.dr.len() == 12));
    assert!(mse(&plant.cable(), &lin.eval(&r_goal)).unwrap() <= 1e-6);
}

#[test]
fn dof_scales_bound_the_scaled_norm() {
    // DOF 1 is a rotation with scale 0.1: one unit of it counts as 10 units.
    let m = 2;
    let lin = Linear::random(m, 3, 7);
    let goal = Goal::new(lin.eval(&[0.0, 2.0]), 1e-8);
    let mut config = PlannerConfig::new(
        vec![goal],
        vec![vec![vec![0.2, 0.0], vec![0.2, 0.2]]],
        common::THESIS_STEPS,
    );
    config.sample_increment = 0.5;
    config.dof_scales = Some(dlo_jacobian::DofScales::new(vec![1.0, 0.1]).unwrap());
    let planner = Planner::new(config, TestLs::boxed(m, 9)).unwrap();
    let outcome = planner.run(&mut lin.plant(vec![0.0, 0.0]));
    assert!(outcome.is_done(), "{:?}", outcome.result);
    for (_, norm, _) in decisions(&outcome.trace) {
        assert!(norm <= 5.0 + 1e-9);
    }
    // 1.8 rad of DOF 1 is 18 scaled units: four decisions of 5.
    assert_eq!(decisions(&outcome.trace).len(), 4);
    for s in &outcome.trace.samples {
        let scaled = (s.commanded[0].powi(2) + (s.commanded[1] / 0.1).powi(2)).sqrt();
        assert!(scaled <= 0.5 + 1e-9);
    }
}

#[test]
fn identical_inputs_give_bit_identical_traces() {
    let run = || {
        let (lin, r0, config) = common::two_goal_linear_run();
        let planner = Planner::new(config, TestLs::boxed(4, 15)).unwrap();
        let outcome = planner.run(&mut lin.plant(r0));
        assert!(outcome.is_done());
        serde_json::to_string(&outcome.trace).unwrap()
    };
    let a = run();
    let b = run();
    assert_eq!(a, b);
    // The trace reads back (serde_json's default float parsing may differ in the
    // last bit, so compare the structure and the values to 1e-12).
    let back: dlo_planner::Trace = serde_json::from_str(&a).unwrap();
    let orig: dlo_planner::Trace = serde_json::from_str(&b).unwrap();
    assert_eq!(back.samples.len(), orig.samples.len());
    assert_eq!(back.events.len(), orig.events.len());
    for (x, y) in back.samples.iter().zip(&orig.samples) {
        assert!((x.mse - y.mse).abs() <= 1e-12 * y.mse.abs().max(1.0));
    }
    assert_eq!(back.goal_table_markdown().lines().count(), 4);
    assert!(back.goal_rows().iter().all(|r| r.reached));
}

#[test]
fn planner_and_outputs_are_send() {
    fn assert_send<T: Send>() {}
    assert_send::<Planner>();
    assert_send::<dlo_planner::Outcome>();
    assert_send::<dlo_planner::Trace>();
}
