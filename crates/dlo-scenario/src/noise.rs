//! The simulated tracker: what the plant adds to the true tracking points and gripper
//! configuration before the planner sees them ([`NoiseSpec`]), seeded and
//! deterministic.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::spec::{NoiseSpec, OCCLUSION_FRAMES};

/// A seeded tracker with the errors of a [`NoiseSpec`].
#[derive(Debug, Clone)]
pub struct Tracker {
    spec: NoiseSpec,
    rng: ChaCha8Rng,
    /// First hidden point of the current occlusion, once one was placed.
    occlusion: Option<usize>,
}

/// One observation as the tracker reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracked {
    /// Flattened points; a hidden point's coordinates are NaN.
    pub points: Vec<f64>,
    /// One flag per point: whether it was seen.
    pub visible: Vec<bool>,
    /// The observed gripper configuration.
    pub gripper: Vec<f64>,
}

impl Tracker {
    /// A tracker drawing from `seed`.
    pub fn new(spec: NoiseSpec, seed: u64) -> Self {
        Self {
            spec,
            rng: ChaCha8Rng::seed_from_u64(seed),
            occlusion: None,
        }
    }

    /// Whether the tracker changes anything at all.
    pub fn is_perfect(spec: &NoiseSpec) -> bool {
        spec.std_dev == 0.0
            && (spec.outlier_fraction == 0.0 || spec.outlier_magnitude == 0.0)
            && occluded_len(spec, usize::MAX) == 0
            && spec.gripper_std_dev == 0.0
    }

    /// Observes the true points (`[x, y, z]` each) and configuration `r`;
    /// `rotation[k]` says DOF `k` is an angle in radians (its noise is given in degrees).
    pub fn observe(&mut self, truth: &[[f64; 3]], r: &[f64], rotation: &[bool]) -> Tracked {
        let n = truth.len();
        let visible = self.occlude(n);
        let mut points = Vec::with_capacity(3 * n);
        for (p, &seen) in truth.iter().zip(&visible) {
            let q = self.point(p);
            points.extend(if seen { q } else { [f64::NAN; 3] });
        }
        let g = self.spec.gripper_std_dev;
        let gripper = r
            .iter()
            .zip(rotation)
            .map(|(&x, &rot)| {
                if g == 0.0 {
                    return x;
                }
                let e: f64 = StandardNormal.sample(&mut self.rng);
                x + e * if rot { g.to_radians() } else { g }
            })
            .collect();
        Tracked {
            points,
            visible,
            gripper,
        }
    }

    /// The visibility flags of this observation: one contiguous hidden run.
    fn occlude(&mut self, n: usize) -> Vec<bool> {
        let len = occluded_len(&self.spec, n);
        let mut visible = vec![true; n];
        if len == 0 {
            return visible;
        }
        let moves = self.occlusion.is_none() || self.rng.random_ratio(1, OCCLUSION_FRAMES);
        if moves {
            self.occlusion = Some(self.rng.random_range(0..=n - len));
        }
        let start = self.occlusion.unwrap_or(0).min(n - len);
        visible[start..start + len]
            .iter_mut()
            .for_each(|v| *v = false);
        visible
    }

    /// One point as the tracker sees it: an outlier or the truth plus Gaussian noise.
    fn point(&mut self, p: &[f64; 3]) -> [f64; 3] {
        let f = self.spec.outlier_fraction;
        if f > 0.0 && self.rng.random_bool(f) {
            let dir = self.unit_vector();
            let a = self.spec.outlier_magnitude;
            return [p[0] + a * dir[0], p[1] + a * dir[1], p[2] + a * dir[2]];
        }
        let s = self.spec.std_dev;
        if s == 0.0 {
            return *p;
        }
        let mut q = *p;
        for v in &mut q {
            let e: f64 = StandardNormal.sample(&mut self.rng);
            *v += s * e;
        }
        q
    }

    /// A uniformly random direction (a normalised Gaussian vector).
    fn unit_vector(&mut self) -> [f64; 3] {
        loop {
            let v: [f64; 3] = std::array::from_fn(|_| StandardNormal.sample(&mut self.rng));
            let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if norm > 1e-9 {
                return [v[0] / norm, v[1] / norm, v[2] / norm];
            }
        }
    }
}

/// Points hidden per observation of `n` points: `round(missing_fraction n)`, never all.
fn occluded_len(spec: &NoiseSpec, n: usize) -> usize {
    if spec.missing_fraction <= 0.0 || n == 0 {
        return 0;
    }
    let len = (spec.missing_fraction * n.min(1 << 40) as f64).round() as usize;
    len.min(n.saturating_sub(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> NoiseSpec {
        NoiseSpec {
            std_dev: 0.5,
            outlier_fraction: 0.0,
            outlier_magnitude: 0.0,
            missing_fraction: 0.0,
            gripper_std_dev: 0.0,
        }
    }

    fn line(n: usize) -> Vec<[f64; 3]> {
        (0..n).map(|i| [i as f64, 0.0, 0.0]).collect()
    }

    #[test]
    fn gaussian_noise_has_the_asked_spread_and_is_seeded() {
        let truth = line(100);
        let mut a = Tracker::new(spec(), 7);
        let mut sum = 0.0;
        let mut count = 0.0;
        for _ in 0..100 {
            let t = a.observe(&truth, &[1.0], &[false]);
            assert_eq!(t.gripper, vec![1.0]);
            for (k, v) in t.points.iter().enumerate() {
                let e = v - truth[k / 3][k % 3];
                sum += e * e;
                count += 1.0;
            }
        }
        let std = (sum / count).sqrt();
        assert!((std - 0.5).abs() < 0.01, "std {std}");
        let first = |seed| Tracker::new(spec(), seed).observe(&truth, &[0.0], &[false]);
        assert_eq!(first(7).points, first(7).points);
        assert_ne!(first(7).points, first(8).points);
    }

    #[test]
    fn outliers_sit_at_their_magnitude_in_about_their_fraction() {
        let truth = line(200);
        let s = NoiseSpec {
            std_dev: 0.0,
            outlier_fraction: 0.1,
            outlier_magnitude: 10.0,
            ..spec()
        };
        let mut t = Tracker::new(s, 3);
        let mut outliers = 0;
        for _ in 0..50 {
            let obs = t.observe(&truth, &[], &[]);
            for (i, p) in truth.iter().enumerate() {
                let d: f64 = (0..3).map(|k| (obs.points[3 * i + k] - p[k]).powi(2)).sum();
                if d > 0.0 {
                    assert!((d.sqrt() - 10.0).abs() < 1e-9);
                    outliers += 1;
                }
            }
        }
        let fraction = outliers as f64 / (200.0 * 50.0);
        assert!((fraction - 0.1).abs() < 0.01, "fraction {fraction}");
    }

    #[test]
    fn an_occlusion_is_one_run_of_the_asked_length_that_moves() {
        let truth = line(85);
        let s = NoiseSpec {
            missing_fraction: 0.05,
            ..spec()
        };
        let mut t = Tracker::new(s, 11);
        let mut starts = std::collections::BTreeSet::new();
        for _ in 0..2000 {
            let obs = t.observe(&truth, &[], &[]);
            let hidden: Vec<usize> = (0..85).filter(|&i| !obs.visible[i]).collect();
            assert_eq!(hidden.len(), 4);
            assert_eq!(hidden[3] - hidden[0], 3, "contiguous: {hidden:?}");
            assert!(obs.points[3 * hidden[0]].is_nan());
            starts.insert(hidden[0]);
        }
        // About 2000 / OCCLUSION_FRAMES places, never one per frame.
        assert!((3..40).contains(&starts.len()), "{} places", starts.len());
    }

    #[test]
    fn gripper_noise_is_in_degrees_for_rotations() {
        let s = NoiseSpec {
            std_dev: 0.0,
            gripper_std_dev: 1.0,
            ..spec()
        };
        let mut t = Tracker::new(s, 5);
        let (mut lin, mut rot) = (0.0, 0.0);
        for _ in 0..2000 {
            let obs = t.observe(&[], &[0.0, 0.0], &[false, true]);
            lin += obs.gripper[0].powi(2);
            rot += obs.gripper[1].powi(2);
        }
        let (lin, rot) = ((lin / 2000.0).sqrt(), (rot / 2000.0).sqrt());
        assert!((lin - 1.0).abs() < 0.05, "{lin}");
        assert!(
            (rot - 1f64.to_radians()).abs() < 0.05 * 1f64.to_radians(),
            "{rot}"
        );
        assert!(Tracker::is_perfect(&NoiseSpec {
            std_dev: 0.0,
            ..spec()
        }));
        assert!(!Tracker::is_perfect(&s));
    }
}
