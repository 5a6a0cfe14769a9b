//! A cantilever under its own weight, beside beam theory.
//!
//! Run it with `cargo run -p dlo-rod --example cantilever`.
//!
//! A steel wire, 500 mm long and 2 mm thick, is clamped horizontally at one end and
//! sags under its weight. For a small deflection, Euler-Bernoulli beam theory gives
//! the tip deflection `w L^4 / (8 EI)` (`w` the weight per length, `EI` the bending
//! stiffness). The example builds the rod with [`RodParams`], clamps its start with
//! [`Rod::clamp`], finds the equilibrium with [`Rod::equilibrate`] for three
//! discretisations, and prints the tip deflection beside the formula.
//!
//! Which length goes into the formula: the clamp holds the first *edge* of the
//! discrete rod (the end node and the next one), so the rod is built in at the middle
//! of that edge and the free length is `L - l/2` (`l` the edge length), which tends
//! to `L` as the rod is refined. The example compares with both and returns an error
//! unless, with the free length, the finest rod is within 1 % of beam theory and the
//! error falls as the rod is refined.
//!
//! Units are the caller's; here mm, kg and s, so forces are in kg mm / s^2 and the
//! Young's modulus of steel, 200 GPa, is 2e8 kg / (mm s^2).

use dlo_rod::{End, Rod, RodParams};
use nalgebra::{Isometry3, Point3, Vector3};

/// Length of the wire (mm).
const LENGTH: f64 = 500.0;
/// Radius of the wire (mm).
const RADIUS: f64 = 1.0;
/// Young's modulus of steel (kg / (mm s^2)).
const YOUNG: f64 = 2e8;
/// Density of steel (kg / mm^3).
const DENSITY: f64 = 7.85e-6;
/// Gravity (mm / s^2), along -z.
const GRAVITY: f64 = 9810.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let linear_density = DENSITY * std::f64::consts::PI * RADIUS * RADIUS;
    println!(
        "steel wire: L = {LENGTH} mm, r = {RADIUS} mm, E = {YOUNG:e}, w = {:.4} per mm\n",
        linear_density * GRAVITY
    );
    println!(
        "{:>6} {:>10} {:>16} {:>16} {:>9} {:>7}",
        "nodes", "tip (mm)", "theory, L (mm)", "theory, L - l/2", "error", "Newton"
    );
    let mut errors = Vec::new();
    for nodes in [11, 21, 41] {
        let params = RodParams::new(LENGTH, nodes, RADIUS, YOUNG)
            .with_poisson_ratio(0.3)
            .with_linear_density(linear_density)
            .with_gravity(Vector3::new(0.0, 0.0, -GRAVITY));
        // A straight rod from the origin along +x, its start clamped where it is. The
        // clamp's pose is the end node's position, its +x axis the cable's tangent.
        let mut rod = Rod::straight(params, Point3::origin(), Vector3::x())?;
        rod.clamp(End::Start, Isometry3::identity())?;
        let report = rod.equilibrate()?;

        let tip = rod.nodes()[nodes - 1];
        let deflection = -tip.z;
        let w = params.linear_density() * GRAVITY;
        let ei = params.stiffness().bend[0];
        let free = LENGTH - 0.5 * params.edge_length();
        let theory = |l: f64| w * l.powi(4) / (8.0 * ei);
        let error = (deflection - theory(free)) / theory(free);
        println!(
            "{nodes:>6} {deflection:>10.4} {:>16.4} {:>16.4} {:>8.3}% {:>7}",
            theory(LENGTH),
            theory(free),
            100.0 * error,
            report.iterations
        );
        errors.push(error.abs());
    }
    println!(
        "\ntheory: wL^4 / 8EI with the whole length L, and with the free length L - l/2\n\
         (l the edge length: the clamp builds the rod in there); the error is against the\n\
         latter; Newton: the solver's iterations"
    );

    let finest = errors[errors.len() - 1];
    if finest > 0.01 {
        return Err(format!("the finest rod is {:.2} % off beam theory", 100.0 * finest).into());
    }
    if !errors.windows(2).all(|e| e[1] < e[0]) {
        return Err(format!("the error does not fall with refinement: {errors:?}").into());
    }
    Ok(())
}
