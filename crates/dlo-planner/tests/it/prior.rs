//! The diminishing-rigidity prior: its Jacobian against finite differences of the
//! rigid motion it generalises, and the planner starting, regularised and running on
//! it alone, without an initial motion, on a plant that bends as the prior says.

use crate::common;

use common::{MapPlant, TestLs};
use dlo_planner::{
    CableGeometry, ConfigError, DiminishingRigidity, DofMotion, Event, Failure, Goal, Planner,
    PlannerConfig, Prior, PriorUse, Regularisation, mse,
};
use nalgebra::{DVector, Rotation3, Vector3};

const N_T: usize = 11;
const LENGTH: f64 = 100.0;

/// A planar cable along x from 0 to LENGTH, gently curved, held at its start by a
/// gripper with DOF (x, y, yaw).
fn rest(i: usize) -> Vector3<f64> {
    let s = arc(i);
    Vector3::new(s, 5.0 * (s / LENGTH * 3.0).sin(), 1.0)
}

fn arc(i: usize) -> f64 {
    LENGTH * i as f64 / (N_T - 1) as f64
}

fn geometry() -> CableGeometry {
    CableGeometry {
        point_arc_lengths: (0..N_T).map(arc).collect(),
        grasps: vec![0.0],
        dofs: vec![
            DofMotion::Translation {
                gripper: 0,
                axis: [1.0, 0.0, 0.0],
            },
            DofMotion::Translation {
                gripper: 0,
                axis: [0.0, 2.0, 0.0],
            },
            DofMotion::Rotation {
                gripper: 0,
                axis: [0.0, 0.0, 1.0],
            },
        ],
    }
}

/// The plant: each point follows the gripper's translation with weight
/// `exp(-k_t s)` and turns about the grasp by `exp(-k_r s)` times the gripper's
/// yaw. Its Jacobian at `r = 0` is the diminishing-rigidity one for `(k_t, k_r)`.
fn bending(k_t: f64, k_r: f64) -> impl Fn(&[f64]) -> Vec<f64> {
    move |r: &[f64]| {
        let grasp = rest(0);
        (0..N_T)
            .flat_map(|i| {
                let s = arc(i);
                let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), r[2] * (-k_r * s).exp());
                let p = grasp
                    + turn * (rest(i) - grasp)
                    + Vector3::new(r[0], r[1], 0.0) * (-k_t * s).exp();
                [p.x, p.y, p.z]
            })
            .collect()
    }
}

fn model(k_t: f64, k_r: f64) -> DiminishingRigidity {
    DiminishingRigidity {
        translation: k_t,
        rotation: k_r,
    }
}

#[test]
fn the_jacobian_is_the_plants_own_by_finite_differences() {
    // The plant's Jacobian at r = 0 is the model's, column by column, for rigid
    // (k = 0) and diminishing constants alike.
    for (k_t, k_r) in [(0.0, 0.0), (0.01, 0.03), (0.05, 0.002)] {
        let plant = bending(k_t, k_r);
        let points = plant(&[0.0, 0.0, 0.0]);
        let a = model(k_t, k_r).jacobian(&geometry(), &points);
        assert_eq!(a.shape(), (3 * N_T, 3));
        let h = 1e-6;
        for j in 0..3 {
            let mut plus = [0.0; 3];
            let mut minus = [0.0; 3];
            plus[j] = h;
            minus[j] = -h;
            let fd =
                (DVector::from_vec(plant(&plus)) - DVector::from_vec(plant(&minus))) / (2.0 * h);
            let err = (a.column(j) - &fd).amax();
            assert!(err < 1e-7, "k = ({k_t}, {k_r}), column {j}: {err}");
        }
    }
}

#[test]
fn the_effect_decays_with_arc_length_and_vanishes_at_the_grasp() {
    let points = bending(0.0, 0.0)(&[0.0; 3]);
    let a = model(0.02, 0.04).jacobian(&geometry(), &points);
    for i in 0..N_T {
        let s = arc(i);
        // The translation along y (axis given as (0, 2, 0): normalised).
        assert!((a[(3 * i + 1, 1)] - (-0.02 * s).exp()).abs() < 1e-15);
        assert_eq!(a[(3 * i, 1)], 0.0);
    }
    // The rotation moves the grasp point itself not at all.
    assert_eq!(a.fixed_view::<3, 1>(0, 2).norm(), 0.0);
}

#[test]
fn a_grasp_between_or_beyond_the_points_is_interpolated_or_extrapolated() {
    let points = bending(0.0, 0.0)(&[0.0; 3]);
    let mut g = geometry();
    for grasp in [25.0, -10.0, 130.0] {
        g.grasps = vec![grasp];
        let a = model(0.0, 0.0).jacobian(&g, &points);
        // A rigid rotation about the grasp point p_g: column = z x (p_i - p_g), so
        // p_g = p_i - (column rotated back by -90 degrees) for every point alike.
        let centres: Vec<Vector3<f64>> = (0..N_T)
            .map(|i| {
                let c = a.fixed_view::<3, 1>(3 * i, 2);
                rest(i) - Vector3::new(c[1], -c[0], 0.0)
            })
            .collect();
        for c in &centres {
            assert!((c - centres[0]).norm() < 1e-12, "grasp {grasp}");
        }
        // On the polyline at that arc length (or its extension along an end segment).
        let (i, j) = if grasp < 0.0 {
            (0, 1)
        } else if grasp > LENGTH {
            (N_T - 2, N_T - 1)
        } else {
            (2, 3)
        };
        let t = (grasp - arc(i)) / (arc(j) - arc(i));
        let expected = rest(i) + (rest(j) - rest(i)) * t;
        assert!(
            (centres[0].xy() - expected.xy()).norm() < 1e-12,
            "grasp {grasp}"
        );
    }
}

fn config(prior: Option<Prior>, paths: Vec<Vec<Vec<f64>>>) -> PlannerConfig {
    let goal = Goal::new(bending(0.01, 0.02)(&[8.0, -12.0, 0.3]), 1e-3);
    let mut c = PlannerConfig::new(vec![goal], paths, common::THESIS_STEPS);
    c.sample_increment = 0.1;
    c.step_bound = 2.0;
    c.t_max = 50;
    c.n_max = 200;
    c.prior = prior;
    c
}

fn prior(usage: PriorUse) -> Prior {
    // Deliberately off the plant's constants (0.01, 0.02).
    Prior {
        model: model(0.02, 0.01),
        geometry: geometry(),
        usage,
    }
}

fn run(config: PlannerConfig) -> (dlo_planner::Outcome, Vec<f64>) {
    let planner = Planner::new(config, TestLs::boxed(3, 3 * N_T)).unwrap();
    let mut plant = MapPlant::new(vec![0.0; 3], bending(0.01, 0.02));
    let outcome = planner.run(&mut plant);
    (outcome, plant.cable())
}

#[test]
fn without_a_prior_or_an_initial_motion_the_first_fit_fails() {
    let (outcome, _) = run(config(None, Vec::new()));
    assert!(
        matches!(outcome.result, Err(Failure::Estimator { .. })),
        "{:?}",
        outcome.result
    );
}

#[test]
fn the_prior_starts_a_task_without_an_initial_motion() {
    let goal = config(None, Vec::new()).goals[0].points.clone();
    for usage in [
        PriorUse::Start,
        PriorUse::Regularised(Regularisation::default()),
        PriorUse::Alone,
    ] {
        let (outcome, cable) = run(config(Some(prior(usage)), Vec::new()));
        assert!(outcome.is_done(), "{usage:?}: {:?}", outcome.result);
        assert!(mse(&cable, &goal).unwrap() <= 1e-3, "{usage:?}");
        // The first decision comes before any sample: from the prior.
        let first = outcome
            .trace
            .events
            .iter()
            .find_map(|e| match e {
                Event::Decision { sample, .. } => Some(*sample),
                _ => None,
            })
            .unwrap();
        assert_eq!(first, 0, "{usage:?}");
        let fitted = outcome
            .trace
            .refits()
            .filter(|(_, _, r)| r.samples > 0)
            .count();
        if usage == PriorUse::Alone {
            assert_eq!(outcome.trace.estimator, "diminishing-rigidity");
            assert_eq!(fitted, 0, "the prior alone never fits the samples");
        } else {
            assert!(fitted > 0, "{usage:?}: the samples were fitted");
        }
    }
}

#[test]
fn a_prior_changes_nothing_once_the_estimator_has_fitted_with_start() {
    // With initial motions, Start's prior is never the model in use after the first
    // fit: the run is the one without a prior, bit for bit.
    let paths = vec![vec![
        vec![1.0, 0.0, 0.0],
        vec![1.0, 1.0, 0.0],
        vec![1.0, 1.0, 0.05],
    ]];
    let (plain, _) = run(config(None, paths.clone()));
    let (with, _) = run(config(Some(prior(PriorUse::Start)), paths));
    assert!(plain.is_done(), "{:?}", plain.result);
    let r = |o: &dlo_planner::Outcome| -> Vec<Vec<f64>> {
        o.trace.samples.iter().map(|s| s.r.clone()).collect()
    };
    assert_eq!(r(&plain), r(&with));
}

#[test]
fn out_of_range_constants_and_geometry_are_refused_naming_the_field() {
    let check = |p: Prior, field: &str| {
        let err = Planner::new(config(Some(p), Vec::new()), TestLs::boxed(3, 3 * N_T)).unwrap_err();
        match &err {
            ConfigError::InvalidParameter { field: f, .. }
            | ConfigError::DimensionMismatch { field: f, .. } => {
                assert_eq!(f, field, "{err}")
            }
            other => panic!("{other:?}"),
        }
    };
    let mut p = prior(PriorUse::Start);
    p.model.translation = -1.0;
    check(p, "prior.model.translation");
    let mut p = prior(PriorUse::Start);
    p.model.rotation = f64::NAN;
    check(p, "prior.model.rotation");
    let mut p = prior(PriorUse::Start);
    p.geometry.point_arc_lengths[4] = p.geometry.point_arc_lengths[3];
    check(p, "prior.geometry.point_arc_lengths[4]");
    let mut p = prior(PriorUse::Start);
    p.geometry.point_arc_lengths.pop();
    check(p, "prior.geometry.point_arc_lengths");
    let mut p = prior(PriorUse::Start);
    p.geometry.dofs.pop();
    check(p, "prior.geometry.dofs");
    let mut p = prior(PriorUse::Start);
    p.geometry.dofs[2] = DofMotion::Rotation {
        gripper: 1,
        axis: [0.0, 0.0, 1.0],
    };
    check(p, "prior.geometry.dofs[2].gripper");
    let mut p = prior(PriorUse::Start);
    p.geometry.dofs[0] = DofMotion::Translation {
        gripper: 0,
        axis: [0.0, 0.0, 0.0],
    };
    check(p, "prior.geometry.dofs[0].axis");
    let p = prior(PriorUse::Regularised(Regularisation {
        samples: 0.0,
        ..Regularisation::default()
    }));
    check(p, "prior.usage.samples");
    let p = prior(PriorUse::Regularised(Regularisation {
        half_life: -1.0,
        ..Regularisation::default()
    }));
    check(p, "prior.usage.half_life");
}
