//! The planner driving the concrete estimators of dlo-jacobian (built through
//! `EstimatorConfig`), on a linear and on a nonlinear plant.

use crate::common;

use common::{Linear, MapPlant, complex_square_cable as cable, polar, staircase};
use dlo_jacobian::EstimatorKind;
use dlo_planner::Failure;
use dlo_planner::{Goal, Planner, PlannerConfig, mse};

#[test]
fn every_estimator_reaches_linear_goals() {
    let m = 4;
    let lin = Linear::random(m, 6, 41);
    let r0 = vec![0.0; m];
    let targets = [[6.0, -3.0, 2.0, 1.0], [2.0, 4.0, -4.0, 3.0]];
    for kind in EstimatorKind::ALL {
        let goals = vec![
            Goal::new(lin.eval(&targets[0]), 0.5),
            Goal::new(lin.eval(&targets[1]), 1e-3),
        ];
        let mut config = PlannerConfig::new(goals, vec![staircase(&r0, 2.0)], common::THESIS_STEPS);
        config.sample_increment = 0.5;
        config.t_max = 25;
        config.n_max = 200;
        let estimator = kind.default_config().build(m, 18).unwrap();
        let planner = Planner::new(config, estimator).unwrap();
        let mut plant = lin.plant(r0.clone());
        let outcome = planner.run(&mut plant);
        assert!(outcome.is_done(), "{kind}: {:?}", outcome.result);
        assert_eq!(outcome.trace.estimator, kind.name());
        assert!(
            mse(&plant.cable(), &lin.eval(&targets[1])).unwrap() <= 1e-3,
            "{kind}"
        );
    }
}

fn nonlinear_run(
    kind: EstimatorKind,
    t_max: usize,
    refit_on_zero_step: bool,
) -> (Result<(), Failure>, f64, usize) {
    let target = cable(&polar(10.0, 150.0));
    let start = polar(10.0, 0.0);
    let config = common::complex_square_config(t_max, refit_on_zero_step);
    let estimator = kind.default_config().build(2, 6).unwrap();
    let planner = Planner::new(config, estimator).unwrap();
    let mut plant = MapPlant::new(start, cable);
    let outcome = planner.run(&mut plant);
    let fits = outcome.trace.refits().count();
    (outcome.result, mse(&plant.cable(), &target).unwrap(), fits)
}

#[test]
fn forward_batch_estimators_need_the_periodic_refit() {
    for kind in [EstimatorKind::ForwardLs, EstimatorKind::RobustLs] {
        // (Without the refit at a zero step, which would stand in for the periodic one.)
        let (with, mse_with, fits) = nonlinear_run(kind, 20, false);
        assert!(with.is_ok(), "{kind}: {with:?}");
        assert!(mse_with <= 1e-4 && fits > 5, "{kind}");
        let (without, mse_without, fits) = nonlinear_run(kind, usize::MAX / 2, false);
        assert!(
            without.is_err() && mse_without > 100.0 && fits == 1,
            "{kind}: {without:?}"
        );
    }
}

#[test]
fn every_estimator_ends_the_nonlinear_run() {
    // Whatever the estimator makes of it, the run ends: done, or a typed failure.
    for kind in EstimatorKind::ALL {
        for (t_max, refit) in [(20, true), (usize::MAX / 2, true), (usize::MAX / 2, false)] {
            let (result, final_mse, _) = nonlinear_run(kind, t_max, refit);
            match result {
                Ok(()) => assert!(final_mse <= 1e-4, "{kind}"),
                Err(f) => assert!(final_mse > 1e-4, "{kind}: {f}"),
            }
        }
    }
}
