//! A cantilever under its own weight, beside beam theory.
//!
//! Run it with `cargo run -p dlo-rod --example cantilever`.
//!
//! A steel wire, 200 mm long and 2 mm thick, is clamped horizontally at one end and
//! sags under its weight (w L^3 / EI = 0.01: the large-deflection correction to the
//! formula is far below the discretisation's error). For a small deflection, Euler-Bernoulli beam theory gives
//! the tip deflection `w L^4 / (8 EI)` (`w` the weight per length, `EI` the bending
//! stiffness). The example builds the rod with [`RodParams`], clamps its start with
//! [`Rod::clamp`], finds the equilibrium with [`Rod::equilibrate`] for three
//! discretisations, and prints the tip deflection beside the formula.
//!
//! Which length goes into the formula: the whole length `L`. The rod is declared held
//! at its start ([`RodParams::with_held_ends`]), so the clamp holds the middle of the
//! first edge at the gripper, with half an edge inside the jaws, and the free length is
//! `L` whatever the number of nodes. The example returns an error unless the error
//! falls at second order (at least 3.5 times each time the edges halve) and the
//! finest rod is within 0.1 % of beam theory.
//!
//! Units are the caller's; here mm, kg and s, so forces are in kg mm / s^2 and the
//! Young's modulus of steel, 200 GPa, is 2e8 kg / (mm s^2).

use dlo_rod::{End, HeldEnds, Rod, RodParams};
use nalgebra::{Isometry3, Point3, Vector3};

/// Length of the wire (mm).
const LENGTH: f64 = 200.0;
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
        "{:>6} {:>10} {:>12} {:>9} {:>7}",
        "nodes", "tip (mm)", "theory (mm)", "error", "Newton"
    );
    let mut errors = Vec::new();
    for nodes in [11, 21, 41] {
        let params = RodParams::new(LENGTH, nodes, RADIUS, YOUNG)
            .with_held_ends(HeldEnds::START)
            .with_poisson_ratio(0.3)
            .with_linear_density(linear_density)
            .with_gravity(Vector3::new(0.0, 0.0, -GRAVITY));
        // A straight rod from the origin along +x, its start clamped where it is. The
        // clamp's pose is the clamp point (the middle of the first edge), its +x axis
        // the cable's tangent.
        let mut rod = Rod::straight(params, Point3::origin(), Vector3::x())?;
        rod.clamp(End::Start, Isometry3::identity())?;
        let report = rod.equilibrate()?;

        let tip = rod.nodes()[nodes - 1];
        let deflection = -tip.z;
        let w = params.linear_density() * GRAVITY;
        let ei = params.stiffness().bend[0];
        let theory = w * LENGTH.powi(4) / (8.0 * ei);
        let error = (deflection - theory) / theory;
        println!(
            "{nodes:>6} {deflection:>10.4} {theory:>12.4} {:>8.4}% {:>7}",
            100.0 * error,
            report.iterations
        );
        errors.push(error.abs());
    }
    println!("\ntheory: wL^4 / 8EI; Newton: the solver's iterations");

    let finest = errors[errors.len() - 1];
    if finest > 0.001 {
        return Err(format!("the finest rod is {:.2} % off beam theory", 100.0 * finest).into());
    }
    if !errors.windows(2).all(|e| e[1] * 3.5 < e[0]) {
        return Err(format!("the error does not fall at second order: {errors:?}").into());
    }
    Ok(())
}
