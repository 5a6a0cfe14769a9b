//! Test doubles shared by the integration tests: a small least-squares estimator
//! (so the tests do not depend on the concrete estimators of dlo-jacobian) and
//! synthetic plants.
#![allow(dead_code, unreachable_pub)]

use dlo_jacobian::{Estimator, FitReport, JacobianError, Sample, SampleWindow};
use dlo_planner::{Goal, Observation, ObstacleId, PlannerConfig, Plant, StepSizes};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The thesis's step sizes (millimetres): a step bound of 5 in samples of 0.05.
pub const THESIS_STEPS: StepSizes = StepSizes {
    step_bound: 5.0,
    sample_increment: 0.05,
};

/// Forward least squares over the window (`A = argmin ||R A^T - C||`, via SVD),
/// then `G = pinv(A)`. Fails with `RankDeficient` when `dR` has rank < m.
#[derive(Debug, Clone)]
pub struct TestLs {
    m: usize,
    d: usize,
    g: Option<DMatrix<f64>>,
    a: Option<DMatrix<f64>>,
}

impl TestLs {
    pub fn new(m: usize, d: usize) -> Self {
        Self {
            m,
            d,
            g: None,
            a: None,
        }
    }

    pub fn boxed(m: usize, d: usize) -> Box<dyn Estimator> {
        Box::new(Self::new(m, d))
    }
}

impl Estimator for TestLs {
    fn name(&self) -> &'static str {
        "test-forward-ls"
    }

    fn dims(&self) -> (usize, usize) {
        (self.m, self.d)
    }

    fn observe(&mut self, pushed: Sample<'_>, _: Option<Sample<'_>>) -> Result<(), JacobianError> {
        if pushed.dr.len() != self.m {
            return Err(JacobianError::DimensionMismatch {
                field: "dr",
                expected: self.m,
                got: pushed.dr.len(),
            });
        }
        Ok(())
    }

    fn refit(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        let n = window.len();
        if n < self.m {
            return Err(JacobianError::TooFewSamples {
                have: n,
                need: self.m,
            });
        }
        let mut r = DMatrix::zeros(n, self.m);
        let mut c = DMatrix::zeros(n, self.d);
        for (i, s) in window.iter().enumerate() {
            r.row_mut(i).copy_from_slice(s.dr);
            c.row_mut(i).copy_from_slice(s.dc);
        }
        let svd = r.clone().svd(true, true);
        let smax = svd.singular_values.max();
        let smin = svd.singular_values.min();
        let rank = svd
            .singular_values
            .iter()
            .filter(|&&s| s > 1e-9 * smax)
            .count();
        if rank < self.m {
            return Err(JacobianError::RankDeficient {
                rank,
                required: self.m,
                condition: smax / smin,
            });
        }
        let at = svd
            .solve(&c, 1e-9 * smax)
            .map_err(|e| JacobianError::Numerical {
                stage: "solve",
                detail: e.to_string(),
            })?;
        let a = at.transpose();
        let g = a
            .clone()
            .pseudo_inverse(1e-10)
            .map_err(|e| JacobianError::Numerical {
                stage: "pinv",
                detail: e.to_string(),
            })?;
        if g.iter().any(|v| !v.is_finite()) {
            return Err(JacobianError::Numerical {
                stage: "pinv",
                detail: "non-finite".into(),
            });
        }
        let resid = &r * &at - &c;
        self.a = Some(a);
        self.g = Some(g);
        Ok(FitReport {
            samples: n,
            rank,
            condition_number: smax / smin,
            residual_rms: resid.norm() / ((n * self.d) as f64).sqrt(),
            recomputed_statistics: true,
        })
    }

    fn inverse(&self) -> Option<&DMatrix<f64>> {
        self.g.as_ref()
    }

    fn forward(&self) -> Option<&DMatrix<f64>> {
        self.a.as_ref()
    }

    fn reset(&mut self) {
        self.g = None;
        self.a = None;
    }
}

/// An error a test plant can raise.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PlantError(pub String);

type Map = Box<dyn Fn(&[f64]) -> Vec<f64>>;
type Hook<T> = Box<dyn FnMut(usize, &[f64]) -> T>;

/// A plant `c = f(r)` with optional misbehaviour hooks.
pub struct MapPlant {
    pub r: Vec<f64>,
    pub f: Map,
    /// Fraction of each commanded increment that is executed.
    pub gain: f64,
    /// Called with (observation count, r) to alter the observation.
    pub tamper: Option<Hook<Option<Observation>>>,
    /// Contacts reported, as a function of (observation count, r).
    pub contacts: Option<Hook<Vec<ObstacleId>>>,
    /// Refuse `apply` when this returns an error message.
    pub refuse: Option<Hook<Option<String>>>,
    pub observations: usize,
    pub applies: usize,
}

impl MapPlant {
    pub fn new(r0: Vec<f64>, f: impl Fn(&[f64]) -> Vec<f64> + 'static) -> Self {
        Self {
            r: r0,
            f: Box::new(f),
            gain: 1.0,
            tamper: None,
            contacts: None,
            refuse: None,
            observations: 0,
            applies: 0,
        }
    }

    pub fn cable(&self) -> Vec<f64> {
        (self.f)(&self.r)
    }
}

impl Plant for MapPlant {
    type Error = PlantError;

    fn observe(&mut self) -> Result<Observation, PlantError> {
        let k = self.observations;
        self.observations += 1;
        let mut obs = Observation::from_slices(&(self.f)(&self.r), &self.r);
        if let Some(contacts) = &mut self.contacts {
            obs = obs.with_contacts(contacts(k, &self.r));
        }
        if let Some(tamper) = &mut self.tamper
            && let Some(o) = tamper(k, &self.r)
        {
            obs = o;
        }
        Ok(obs)
    }

    fn apply(&mut self, dr: &[f64]) -> Result<(), PlantError> {
        if let Some(refuse) = &mut self.refuse
            && let Some(msg) = refuse(self.applies, &self.r)
        {
            return Err(PlantError(msg));
        }
        self.applies += 1;
        for (r, d) in self.r.iter_mut().zip(dr) {
            *r += self.gain * d;
        }
        Ok(())
    }
}

/// A random linear cable `c = c0 + J r` with `n_t` tracking points and `m` DOF.
pub struct Linear {
    pub j: DMatrix<f64>,
    pub c0: DVector<f64>,
}

impl Linear {
    pub fn random(m: usize, n_t: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let d = 3 * n_t;
        let j = DMatrix::from_fn(d, m, |_, _| rng.random_range(-1.0..1.0));
        let c0 = DVector::from_fn(d, |i, _| {
            10.0 * (i / 3) as f64 + rng.random_range(-1.0..1.0)
        });
        Self { j, c0 }
    }

    pub fn eval(&self, r: &[f64]) -> Vec<f64> {
        (&self.c0 + &self.j * DVector::from_column_slice(r))
            .as_slice()
            .to_vec()
    }

    pub fn plant(&self, r0: Vec<f64>) -> MapPlant {
        let j = self.j.clone();
        let c0 = self.c0.clone();
        MapPlant::new(r0, move |r| {
            (&c0 + &j * DVector::from_column_slice(r))
                .as_slice()
                .to_vec()
        })
    }
}

/// A staircase path from `r0` that moves each DOF by `step` in turn: enough
/// variety for a full-rank fit.
pub fn staircase(r0: &[f64], step: f64) -> Vec<Vec<f64>> {
    let mut path = Vec::new();
    let mut r = r0.to_vec();
    for i in 0..r0.len() {
        r[i] += step;
        path.push(r.clone());
    }
    path
}

/// A nonlinear plant's cable (no rod): two tracking points, `z = x + i y` itself and
/// `z^2 / 10` (the complex square). The Jacobian of the second point is a rotation by
/// `arg z`, so it turns by more than 90 degrees between `polar(10, 0)` and
/// `polar(10, 150)`.
pub fn complex_square_cable(r: &[f64]) -> Vec<f64> {
    let (x, y) = (r[0], r[1]);
    vec![x, y, 0.0, (x * x - y * y) / 10.0, 2.0 * x * y / 10.0, 0.0]
}

/// The point at `radius` and `angle_deg` degrees.
pub fn polar(radius: f64, angle_deg: f64) -> Vec<f64> {
    let a = angle_deg.to_radians();
    vec![radius * a.cos(), radius * a.sin()]
}

/// A two-goal run on the linear plant `Linear::random(4, 5, 8)` from the origin: the
/// plant, its start and the configuration (samples of 0.3, `t_max` 13, `n_max` 40).
pub fn two_goal_linear_run() -> (Linear, Vec<f64>, PlannerConfig) {
    let m = 4;
    let lin = Linear::random(m, 5, 8);
    let r0 = vec![0.0; m];
    let goals = vec![
        Goal::new(lin.eval(&[3.0, 1.0, -2.0, 4.0]), 0.5),
        Goal::new(lin.eval(&[-3.0, 5.0, 0.0, 1.0]), 1e-4),
    ];
    let mut config = PlannerConfig::new(goals, vec![staircase(&r0, 1.5)], THESIS_STEPS);
    config.sample_increment = 0.3;
    config.t_max = 13;
    config.n_max = 40;
    (lin, r0, config)
}

/// The complex-square plant's run from `polar(10, 0)` to the shape at
/// `polar(10, 150)` (eps 1e-4): a square of initial waypoints, decisions of at most 2
/// in samples of 0.25, `n_max` 60, at most 20 000 samples for the goal, with the
/// thesis's rules ([`PlannerConfig::thesis_rules`]).
pub fn complex_square_config(t_max: usize, refit_on_zero_step: bool) -> PlannerConfig {
    let start = polar(10.0, 0.0);
    let goal = Goal::new(complex_square_cable(&polar(10.0, 150.0)), 1e-4);
    let initial = vec![vec![
        vec![start[0] + 1.0, start[1]],
        vec![start[0] + 1.0, start[1] + 1.0],
        vec![start[0], start[1] + 1.0],
    ]];
    let steps = StepSizes {
        step_bound: 2.0,
        sample_increment: 0.25,
    };
    // The thesis's rules: these runs show what Algorithm 2 does as written.
    let mut c = PlannerConfig::new(vec![goal], initial, steps).thesis_rules();
    c.t_max = t_max;
    c.refit_on_zero_step = refit_on_zero_step;
    c.n_max = 60;
    c.max_samples_per_goal = 20_000;
    c
}
