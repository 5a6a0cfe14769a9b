//! The IPC log barrier (Li et al. 2020) and the choice of its parameters.

use serde::{Deserialize, Serialize};

use super::error::{ContactError, positive};

/// Default activation distance as a fraction of the cable radius (`ĝ = 0.05 r`).
pub const DEFAULT_ACTIVATION_FRACTION: f64 = 0.05;
/// Default resting gap as a fraction of the activation distance (`g_rest = 0.1 ĝ = 0.005 r`).
pub const DEFAULT_REST_GAP_FRACTION: f64 = 0.1;

/// Parameters of the barrier `b(g) = -κ (g - ĝ)² ln(g / ĝ)` for `0 < g < ĝ`, `0` for `g >= ĝ`
/// and `+∞` for `g <= 0`, where `g` is the gap between the cable surface and an obstacle.
///
/// `b` is C² at `g = ĝ` (value, slope and curvature vanish there) and the repulsive force
/// `-b'(g)` grows like `κ ĝ² / g` as `g -> 0`, so no finite load can push the cable through.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BarrierParams {
    /// Activation distance `ĝ` (length units, > 0): gaps at or above it give no force.
    pub activation_distance: f64,
    /// Stiffness `κ` (> 0), in energy per length² (the force at a gap `g` is about `κ ĝ² / g`).
    pub stiffness: f64,
    /// Replace each contact pair's Hessian (6x6 for a segment, 3x3 for a node) by its
    /// projection onto the positive semi-definite cone (IPC practice). `false` (default)
    /// gives the exact Hessian.
    pub project_hessian: bool,
}

impl BarrierParams {
    /// Validated parameters with the exact Hessian.
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if `activation_distance` or `stiffness` is not
    /// finite and positive.
    pub fn new(activation_distance: f64, stiffness: f64) -> Result<Self, ContactError> {
        Ok(Self {
            activation_distance: positive("activation_distance", activation_distance)?,
            stiffness: positive("stiffness", stiffness)?,
            project_hessian: false,
        })
    }

    /// Parameters for a cable of radius `radius` with weight per length `weight_per_length`
    /// (`m g / L`) discretised with edges of length `edge_length`:
    /// `ĝ = 0.05 radius` and `κ` such that one node's weight `w ℓ` resting on a surface is
    /// balanced at the gap `g_rest = 0.1 ĝ = 0.005 radius` (half a percent of the radius).
    ///
    /// For the shipped cable (r = 2.5, w = 23.36, ℓ = 2) this gives ĝ = 0.125, g_rest = 0.0125
    /// and κ ≈ 30.5; the contact stiffness at rest, `b''(g_rest) ≈ w ℓ / g_rest ≈ 4e3`, is
    /// well below the bending stiffness scale `EI / ℓ³ ≈ 6e4`.
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if an argument is not finite and positive.
    ///
    /// ```
    /// # use dlo_rod::contact::BarrierParams;
    /// let p = BarrierParams::for_cable(2.5, 23.36, 2.0).unwrap();
    /// assert!((p.activation_distance - 0.125).abs() < 1e-12);
    /// // The node's weight is balanced at the rest gap.
    /// assert!((-p.derivative(0.0125) - 23.36 * 2.0).abs() < 1e-9);
    /// ```
    pub fn for_cable(
        radius: f64,
        weight_per_length: f64,
        edge_length: f64,
    ) -> Result<Self, ContactError> {
        let radius = positive("radius", radius)?;
        let load = positive("weight_per_length", weight_per_length)?
            * positive("edge_length", edge_length)?;
        let activation = DEFAULT_ACTIVATION_FRACTION * radius;
        let stiffness =
            Self::stiffness_for_load(activation, load, DEFAULT_REST_GAP_FRACTION * activation)?;
        Self::new(activation, stiffness)
    }

    /// The stiffness `κ` for which the barrier with activation distance `activation_distance`
    /// exerts the force `load` at the gap `rest_gap` (`0 < rest_gap < activation_distance`).
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if an argument is not finite and positive or
    /// `rest_gap >= activation_distance`.
    pub fn stiffness_for_load(
        activation_distance: f64,
        load: f64,
        rest_gap: f64,
    ) -> Result<f64, ContactError> {
        let gh = positive("activation_distance", activation_distance)?;
        let load = positive("load", load)?;
        let g = positive("rest_gap", rest_gap)?;
        if g >= gh {
            return Err(ContactError::InvalidParameter {
                field: "rest_gap".into(),
                value: g,
                rule: "< activation_distance",
            });
        }
        let unit = Self {
            activation_distance: gh,
            stiffness: 1.0,
            project_hessian: false,
        };
        Ok(load / -unit.derivative(g))
    }

    /// Barrier value `b(g)` (`+∞` for `g <= 0`, `0` for `g >= ĝ`).
    pub fn energy(&self, g: f64) -> f64 {
        let gh = self.activation_distance;
        if g >= gh {
            0.0
        } else if g > 0.0 {
            let d = g - gh;
            -self.stiffness * d * d * (g / gh).ln()
        } else {
            f64::INFINITY
        }
    }

    /// Barrier slope `b'(g)` (`<= 0`; `-∞` for `g <= 0`, `0` for `g >= ĝ`).
    pub fn derivative(&self, g: f64) -> f64 {
        let gh = self.activation_distance;
        if g >= gh {
            0.0
        } else if g > 0.0 {
            let d = g - gh;
            -self.stiffness * (2.0 * d * (g / gh).ln() + d * d / g)
        } else {
            f64::NEG_INFINITY
        }
    }

    /// Barrier curvature `b''(g)` (`>= 0`; `+∞` for `g <= 0`, `0` for `g >= ĝ`).
    pub fn second_derivative(&self, g: f64) -> f64 {
        let gh = self.activation_distance;
        if g >= gh {
            0.0
        } else if g > 0.0 {
            let d = g - gh;
            -self.stiffness * (2.0 * (g / gh).ln() + 4.0 * d / g - d * d / (g * g))
        } else {
            f64::INFINITY
        }
    }

    /// The gap at which the barrier's force `-b'(g)` equals `force` (> 0), in `(0, ĝ)`;
    /// Newton's method from below (the force is convex and decreasing in the gap, so the
    /// iterates increase monotonically to the root), starting from `hint` (or below it) if
    /// it is in `(0, ĝ)`. `None` if `force` is not finite and positive.
    pub(crate) fn gap_for_force(&self, force: f64, hint: f64) -> Option<f64> {
        if !(force.is_finite() && force > 0.0) {
            return None;
        }
        let gh = self.activation_distance;
        let mut g = if hint > 0.0 && hint < gh {
            hint
        } else {
            0.5 * gh
        };
        for _ in 0..1100 {
            if -self.derivative(g) > force {
                break;
            }
            g *= 0.5;
            if g < f64::MIN_POSITIVE {
                return None;
            }
        }
        for _ in 0..100 {
            let r = -self.derivative(g) - force;
            let next = g + r / self.second_derivative(g);
            if !(next > g && next < gh) || next - g <= 1e-13 * next {
                return Some(if next > g && next < gh { next } else { g });
            }
            g = next;
        }
        Some(g)
    }

    /// The gaps at which contacts at the gaps `g0`, pushed by a linear structure, balance:
    /// `g = g0 + push + C (F(g) - F(g0))` with the barrier's force `F = -b'` (zero from
    /// `ĝ` on), where `push` is the gap change the structure makes with the contact forces
    /// held at `F(g0)` and `C` (symmetric positive definite) its compliance between the
    /// contacts (gap change per unit force).
    ///
    /// In the forces `f = F(g)` these are the optimality conditions of the strictly convex
    /// `ψ(f) = ½ (f - F0)ᵀ C (f - F0) + (g0 + push)ᵀ f - Σ H(f_i)` on `f >= 0`, with
    /// `H' = F⁻¹`: a contact the others lift off has `f_i = 0` and the linear gap
    /// `g_i >= ĝ`. The Hessian `C + diag(1 / b''(g))` is well conditioned even where `C`
    /// is nearly singular (contacts that share a node). Projected Newton from `F0`
    /// (Bertsekas 1982): the contacts at zero force whose linear gap is at or above `ĝ` are
    /// held there, the others take a Newton step, and the step is backtracked along its
    /// projection onto `f >= 0` until ψ decreases (Armijo; near the solution, where ψ's
    /// decrease is below its rounding, until the gap residual halves). `H(f) = f h(f) +
    /// b(h(f))` by parts. `None` if the inputs are out of range (a gap not in `(0, ĝ)`, `C`
    /// not positive definite, non-finite values) or the iteration does not converge.
    pub(crate) fn balanced_gaps(
        &self,
        g0: &[f64],
        push: &[f64],
        compliance: &nalgebra::DMatrix<f64>,
    ) -> Option<Vec<f64>> {
        use nalgebra::{DMatrix, DVector};
        let m = g0.len();
        if push.len() != m || compliance.nrows() != m || compliance.ncols() != m || m == 0 {
            return None;
        }
        let gh = self.activation_distance;
        if !g0.iter().all(|g| *g > 0.0 && *g < gh)
            || !push.iter().chain(compliance.iter()).all(|v| v.is_finite())
            || compliance.clone().cholesky().is_none()
        {
            return None;
        }
        let f0 = DVector::from_iterator(m, g0.iter().map(|g| -self.derivative(*g)));
        let t = DVector::from_iterator(m, (0..m).map(|i| g0[i] + push[i]));
        // The barrier's gaps at the forces f (ĝ at zero force), hinted by the gaps `hint`.
        let gaps = |f: &DVector<f64>, hint: &DVector<f64>| -> Option<DVector<f64>> {
            let mut g = DVector::from_element(m, gh);
            for i in 0..m {
                if f[i] > 0.0 {
                    g[i] = self.gap_for_force(f[i], hint[i])?;
                }
            }
            Some(g)
        };
        // ψ, with H(f) = f h(f) + b(h(f)) (integration by parts, b(ĝ) = 0).
        let psi = |f: &DVector<f64>, g: &DVector<f64>| {
            let d = f - &f0;
            let mut v = 0.5 * d.dot(&(compliance * &d)) + t.dot(f);
            for i in 0..m {
                v -= f[i] * g[i] + self.energy(g[i]);
            }
            v
        };
        // The barrier's stiffness vanishes at ĝ; Newton's scaling uses at least its value at
        // 0.9 ĝ, so that a contact at zero force can take up load again.
        let stiff_floor = self.second_derivative(0.9 * gh);
        let mut f = f0.clone();
        let mut g = DVector::from_column_slice(g0);
        let mut value = psi(&f, &g);
        for _ in 0..200 {
            // ∇ψ: the linear structure's gap minus the barrier's.
            let r = compliance * (&f - &f0) + &t - &g;
            // Held at zero force: the contacts that ψ would push below it.
            let free: Vec<usize> = (0..m).filter(|&i| f[i] > 0.0 || r[i] < 0.0).collect();
            if free.iter().all(|&i| r[i].abs() <= 1e-7 * g[i]) {
                // The linear gap of a contact at zero force (>= ĝ).
                return Some(
                    (0..m)
                        .map(|i| if f[i] > 0.0 { g[i] } else { g[i] + r[i] })
                        .collect(),
                );
            }
            let k = free.len();
            let mut hess = DMatrix::zeros(k, k);
            let mut rhs = DVector::zeros(k);
            for (p, &i) in free.iter().enumerate() {
                rhs[p] = -r[i];
                for (q, &j) in free.iter().enumerate() {
                    hess[(p, q)] = compliance[(i, j)];
                }
                hess[(p, p)] += 1.0 / self.second_derivative(g[i]).max(stiff_floor);
            }
            let d = hess.cholesky()?.solve(&rhs);
            let mut step = DVector::zeros(m);
            for (p, &i) in free.iter().enumerate() {
                step[i] = d[p];
            }
            // Armijo along the projection arc f(α) = max(f + α d, 0).
            let mut alpha = 1.0;
            let mut accepted = None;
            for _ in 0..60 {
                let ft = (&f + &step * alpha).map(|v| v.max(0.0));
                if let Some(gt) = gaps(&ft, &g) {
                    let vt = psi(&ft, &gt);
                    let rt = compliance * (&ft - &f0) + &t - &gt;
                    // Near the solution ψ's decrease is below its rounding: then the residual
                    // must halve instead.
                    let worst =
                        |r: &DVector<f64>| free.iter().map(|&i| r[i].abs()).fold(0.0, f64::max);
                    if vt <= value + 1e-4 * r.dot(&(&ft - &f)) || worst(&rt) <= 0.5 * worst(&r) {
                        accepted = Some((ft, gt, vt));
                        break;
                    }
                }
                alpha *= 0.5;
            }
            let (ft, gt, vt) = accepted?;
            if ft == f {
                return None;
            }
            (f, g, value) = (ft, gt, vt);
        }
        None
    }
}
