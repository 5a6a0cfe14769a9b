//! Physical parameters of a rod and solver settings.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::ParamError;

/// How the shear modulus `G` is given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Shear {
    /// Poisson ratio `nu` in (-1, 0.5]; `G = E / (2 (1 + nu))`.
    PoissonRatio(f64),
    /// Shear modulus `G > 0` directly.
    Modulus(f64),
}

/// How the mass is given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Mass {
    /// Mass of the free length [`RodParams::length`] (>= 0).
    Total(f64),
    /// Mass per unit length (>= 0).
    LinearDensity(f64),
}

/// Cross-section shape.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum CrossSection {
    /// Circular section of the given radius: `A = π r²`, `I1 = I2 = π r⁴ / 4`, `J = π r⁴ / 2`.
    Circular {
        /// Radius (> 0).
        radius: f64,
    },
    /// Elliptical section with semi-axis `a` along the material director `m1` and `b` along `m2`:
    /// `A = π a b`, `I1 = π a³ b / 4` (bending towards `m1`), `I2 = π a b³ / 4`,
    /// `J = π a³ b³ / (a² + b²)`. Gives anisotropic bending.
    Elliptical {
        /// Semi-axis along `m1` (> 0).
        a: f64,
        /// Semi-axis along `m2` (> 0).
        b: f64,
    },
}

/// The ends of the cable a gripper holds, which the discretisation makes room for: a held
/// end's edge straddles the clamp point, half of it inside the gripper's jaws (see
/// [`RodParams::length`] and [`Rod::clamp`](crate::Rod::clamp)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct HeldEnds {
    /// A gripper holds the start (node 0's edge).
    pub start: bool,
    /// A gripper holds the end (node `N - 1`'s edge).
    pub end: bool,
}

impl HeldEnds {
    /// Neither end.
    pub const NONE: Self = Self {
        start: false,
        end: false,
    };
    /// The start only (a cantilever).
    pub const START: Self = Self {
        start: true,
        end: false,
    };
    /// Both ends.
    pub const BOTH: Self = Self {
        start: true,
        end: true,
    };

    /// How many ends are held (0, 1 or 2).
    pub fn count(self) -> usize {
        usize::from(self.start) + usize::from(self.end)
    }
}

/// Physical parameters of a discrete elastic rod. Units are the scene's (shipped scenes: mm, kg, s).
///
/// Build with [`RodParams::new`] and the `with_*` methods; [`RodParams::validate`] checks every rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RodParams {
    /// The cable's free length (> 0): from the clamp point of a held start (or from node 0)
    /// to the clamp point of a held end (or to node `N - 1`). Each held end
    /// ([`held_ends`](Self::held_ends)) adds half an edge inside its gripper, so the rod's
    /// material length is `length + held_ends.count() * edge_length / 2`; clamped at its
    /// held ends, the rod converges to the continuum of length `length` at second order in
    /// the edge length.
    pub length: f64,
    /// Number of nodes (>= 3); the rod has `num_nodes - 1` edges of equal rest length
    /// [`edge_length`](Self::edge_length).
    pub num_nodes: usize,
    /// The ends a gripper holds (default: neither). An end clamped without being declared
    /// held still works, with half an edge less of free cable on that side.
    #[serde(default)]
    pub held_ends: HeldEnds,
    /// Cross-section.
    pub section: CrossSection,
    /// Young's modulus `E` (> 0).
    pub youngs_modulus: f64,
    /// Shear modulus or Poisson ratio.
    pub shear: Shear,
    /// Mass (total or per length).
    pub mass: Mass,
    /// Gravity acceleration vector (finite); the shipped scenes use `(0, 0, -981)` mm/s².
    pub gravity: Vector3<f64>,
    /// Natural (rest) curvature `(k1, k2)` in 1/length, in the material frame: `k1` bends the
    /// rest shape towards `m1`, `k2` towards `m2`. Zero for a straight rest shape.
    /// Rule: `|k| * edge length < 1`.
    pub natural_curvature: Vector2<f64>,
}

impl RodParams {
    /// The most nodes a rod may have (checked by [`validate`](Self::validate), before
    /// anything is allocated): a rod's storage and every solve grow with its nodes.
    pub const MAX_NODES: usize = 1_000_000;

    /// A straight circular rod without mass or gravity, Poisson ratio 0.5.
    pub fn new(length: f64, num_nodes: usize, radius: f64, youngs_modulus: f64) -> Self {
        Self {
            length,
            num_nodes,
            section: CrossSection::Circular { radius },
            youngs_modulus,
            shear: Shear::PoissonRatio(0.5),
            mass: Mass::LinearDensity(0.0),
            gravity: Vector3::zeros(),
            natural_curvature: Vector2::zeros(),
            held_ends: HeldEnds::NONE,
        }
    }

    /// Sets the ends a gripper holds.
    pub fn with_held_ends(mut self, held: HeldEnds) -> Self {
        self.held_ends = held;
        self
    }

    /// Sets the Poisson ratio.
    pub fn with_poisson_ratio(mut self, nu: f64) -> Self {
        self.shear = Shear::PoissonRatio(nu);
        self
    }

    /// Sets the shear modulus.
    pub fn with_shear_modulus(mut self, g: f64) -> Self {
        self.shear = Shear::Modulus(g);
        self
    }

    /// Sets the mass per length.
    pub fn with_linear_density(mut self, rho: f64) -> Self {
        self.mass = Mass::LinearDensity(rho);
        self
    }

    /// Sets the total mass.
    pub fn with_total_mass(mut self, m: f64) -> Self {
        self.mass = Mass::Total(m);
        self
    }

    /// Sets the gravity vector.
    pub fn with_gravity(mut self, g: Vector3<f64>) -> Self {
        self.gravity = g;
        self
    }

    /// Sets the cross-section.
    pub fn with_section(mut self, section: CrossSection) -> Self {
        self.section = section;
        self
    }

    /// Sets the natural curvature `(k1, k2)` (1/length, material frame).
    pub fn with_natural_curvature(mut self, k: Vector2<f64>) -> Self {
        self.natural_curvature = k;
        self
    }

    /// Checks every rule; the error names the field, the value and the rule.
    ///
    /// # Errors
    /// [`ParamError`] for the first rule broken.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("length", self.length)?;
        if self.num_nodes < 3 {
            return Err(ParamError::TooFewNodes {
                value: self.num_nodes,
                min: 3,
            });
        }
        if self.num_nodes > Self::MAX_NODES {
            return Err(ParamError::TooManyNodes {
                value: self.num_nodes,
                max: Self::MAX_NODES,
            });
        }
        match self.section {
            CrossSection::Circular { radius } => {
                positive("radius", radius)?;
            }
            CrossSection::Elliptical { a, b } => {
                positive("section.a", a)?;
                positive("section.b", b)?;
            }
        }
        positive("youngs_modulus", self.youngs_modulus)?;
        match self.shear {
            Shear::PoissonRatio(nu) => {
                if !(nu.is_finite() && nu > -1.0 && nu <= 0.5) {
                    return Err(ParamError::Invalid {
                        field: "poisson_ratio",
                        value: nu,
                        rule: "finite and in (-1, 0.5]",
                    });
                }
            }
            Shear::Modulus(g) => {
                positive("shear_modulus", g)?;
            }
        }
        match self.mass {
            Mass::Total(m) => non_negative("total_mass", m)?,
            Mass::LinearDensity(r) => non_negative("linear_density", r)?,
        };
        for (i, name) in ["gravity.x", "gravity.y", "gravity.z"].iter().enumerate() {
            if !self.gravity[i].is_finite() {
                return Err(ParamError::Invalid {
                    field: name,
                    value: self.gravity[i],
                    rule: "finite",
                });
            }
        }
        for (i, name) in ["natural_curvature.k1", "natural_curvature.k2"]
            .iter()
            .enumerate()
        {
            if !self.natural_curvature[i].is_finite() {
                return Err(ParamError::Invalid {
                    field: name,
                    value: self.natural_curvature[i],
                    rule: "finite",
                });
            }
        }
        let kl = self.natural_curvature.norm() * self.edge_length();
        if kl >= 1.0 {
            return Err(ParamError::Invalid {
                field: "natural_curvature",
                value: self.natural_curvature.norm(),
                rule: "such that |k| * edge length < 1 (refine the rod or lower the curvature)",
            });
        }
        Ok(())
    }

    /// Rest length of one edge: `length / (num_nodes - 1 - held / 2)` for `held` held ends,
    /// so that the free length between the clamp points is `length`.
    pub fn edge_length(&self) -> f64 {
        let edges = (self.num_nodes.max(2) - 1) as f64;
        self.length / (edges - 0.5 * self.held_ends.count() as f64).max(0.5)
    }

    /// Rest length of the rod's material: [`length`](Self::length) and the half edge
    /// inside each held end's gripper.
    pub fn material_length(&self) -> f64 {
        self.edge_length() * (self.num_nodes.max(2) - 1) as f64
    }

    /// Shear modulus `G`.
    pub fn shear_modulus(&self) -> f64 {
        match self.shear {
            Shear::PoissonRatio(nu) => self.youngs_modulus / (2.0 * (1.0 + nu)),
            Shear::Modulus(g) => g,
        }
    }

    /// Mass per unit length.
    pub fn linear_density(&self) -> f64 {
        match self.mass {
            Mass::Total(m) => m / self.length,
            Mass::LinearDensity(r) => r,
        }
    }

    /// Stiffnesses derived from the section and moduli.
    pub fn stiffness(&self) -> Stiffness {
        let e = self.youngs_modulus;
        let g = self.shear_modulus();
        let pi = std::f64::consts::PI;
        let (area, i1, i2, j) = match self.section {
            CrossSection::Circular { radius: r } => {
                let r4 = r.powi(4);
                (pi * r * r, pi * r4 / 4.0, pi * r4 / 4.0, pi * r4 / 2.0)
            }
            CrossSection::Elliptical { a, b } => (
                pi * a * b,
                pi * a.powi(3) * b / 4.0,
                pi * a * b.powi(3) / 4.0,
                pi * a.powi(3) * b.powi(3) / (a * a + b * b),
            ),
        };
        Stiffness {
            stretch: e * area,
            bend: [e * i1, e * i2],
            twist: g * j,
        }
    }

    /// Characteristic force scale `max(weight w L, EI_max / L²)` used by the convergence test.
    pub fn force_scale(&self) -> f64 {
        let s = self.stiffness();
        let weight = self.linear_density() * self.gravity.norm() * self.length;
        let bend = s.bend[0].max(s.bend[1]) / (self.length * self.length);
        weight.max(bend)
    }
}

/// Section stiffnesses of a rod.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stiffness {
    /// Axial stiffness `EA`.
    pub stretch: f64,
    /// Bending stiffnesses `[E I1, E I2]` for curvature towards `m1` and towards `m2`.
    pub bend: [f64; 2],
    /// Torsional stiffness `G J`.
    pub twist: f64,
}

pub(crate) fn positive(field: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ParamError::Invalid {
            field,
            value,
            rule: "finite and > 0",
        })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ParamError::Invalid {
            field,
            value,
            rule: "finite and >= 0",
        })
    }
}

/// Settings of the quasi-static Newton solver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SolverSettings {
    /// Newton iterations allowed per increment. Default 1000: a cable that snaps through
    /// (pulled off a peg, or buckling away from it) releases much energy over a long path
    /// that Newton walks with capped steps ([`Self::max_step_rotation`] and the terms'
    /// jump limits); in the Task C random walk of the contact tests that took up to 900
    /// iterations. A solve that converges normally needs 2 to 10.
    pub max_iterations: usize,
    /// Relative force tolerance: converged when the infinity norm of the free positional gradient
    /// is `<= force_tolerance_rel * F + force_tolerance_abs`, with `F` =
    /// [`RodParams::force_scale`], and the free twist gradient (moments) is
    /// `<= (force_tolerance_rel * F + force_tolerance_abs) * L`. Default `1e-9`.
    pub force_tolerance_rel: f64,
    /// Absolute force floor (scene force units). Default `1e-12`.
    pub force_tolerance_abs: f64,
    /// Largest gripper translation per increment, as a fraction of the rod length. Default `0.05`
    /// (9 mm for the 180 mm Task C cable).
    pub max_increment_translation_rel: f64,
    /// Largest gripper rotation per increment (radians). Default `0.25` (about 14 degrees).
    pub max_increment_rotation: f64,
    /// Largest rotation of any edge tangent (radians, approximately) in one Newton step; twist
    /// angles may change by twice this. Longer steps are scaled down before the line search (as
    /// are steps that would shorten or lengthen an edge by more than 90 %). Default `1.0`.
    pub max_step_rotation: f64,
    /// Backtracking halvings allowed per line search. Default 40.
    pub max_line_search_steps: usize,
    /// Armijo sufficient-decrease constant. Default `1e-4`.
    pub armijo: f64,
    /// How many times a solve that does not converge is tried again from where it started,
    /// each time with 4 times as many increments as the attempt before. Default 2 (up to 16
    /// times the increments). `0` gives up at the first failure. A solve that converges at
    /// the first attempt is not affected.
    #[serde(default = "default_refinements")]
    pub max_refinements: usize,
    /// With terms (contacts), how far the rod may have moved since its own (elastic) Hessian
    /// was last assembled for a Newton step to use that Hessian again: no edge vector may have
    /// changed by more than this fraction of its rest length, and no material director by
    /// more than this (a rotation in radians). The terms' Hessians are always fresh and the
    /// gradient always exact, so the solution meets the same tolerances; the reuse saves the
    /// assembly where the contact barrier, not the rod, is what changes from step to step.
    /// A reused Hessian that is not positive definite, or whose step the line search
    /// refuses, is assembled again at the same iterate. Without terms the chord steps reuse
    /// the whole factor instead. `0` turns reuse off. Default `0.003`.
    #[serde(default = "default_hessian_reuse")]
    pub hessian_reuse_drift: f64,
    /// Newton iterations allowed over one whole solve ([`Rod::equilibrate`](crate::Rod::equilibrate)
    /// or [`Rod::solve_to`](crate::Rod::solve_to)): all its increments and refinements
    /// together. A solve that would need more fails as not converged. A caller that must
    /// bound its work sets it (a deterministic bound: iterations, not time). Default
    /// `usize::MAX` (no bound beyond [`Self::max_iterations`] per increment).
    #[serde(default = "default_total_iterations")]
    pub max_total_iterations: usize,
}

fn default_total_iterations() -> usize {
    usize::MAX
}

fn default_refinements() -> usize {
    2
}

fn default_hessian_reuse() -> f64 {
    0.003
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            max_iterations: 1000,
            force_tolerance_rel: 1e-9,
            force_tolerance_abs: 1e-12,
            max_increment_translation_rel: 0.05,
            max_increment_rotation: 0.25,
            max_step_rotation: 1.0,
            max_line_search_steps: 40,
            armijo: 1e-4,
            max_refinements: default_refinements(),
            hessian_reuse_drift: default_hessian_reuse(),
            max_total_iterations: default_total_iterations(),
        }
    }
}
