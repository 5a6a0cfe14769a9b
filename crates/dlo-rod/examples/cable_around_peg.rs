//! A cable held by two grippers, dragged against a peg.
//!
//! Run it with `cargo run -p dlo-rod --example cable_around_peg`.
//!
//! A soft cable (the shipped tasks' material: r = 2.5 mm, E = 1.5e4) hangs between
//! two grippers 90 mm apart. A vertical peg stands in front of its middle. Both
//! grippers then move sideways together, 1 mm at a time, so the cable is pulled onto
//! the peg and bends around it.
//!
//! The example shows how to
//! - clamp both ends ([`Rod::clamp`]) and move a gripper ([`Rod::solve_to`]);
//! - add rigid obstacles as a contact term: a [`ContactSet`] of [`Obstacle`]s with the
//!   barrier parameters for the cable ([`BarrierParams::for_cable`]), shared with the
//!   rod ([`Rod::add_shared_term`]) so the caller can still query it;
//! - read the contact report ([`ContactSet::report`]): gaps, touching elements, forces.
//!
//! It prints the smallest gap to the peg, the number of touching segments and the
//! peg's force on the cable at every 5 mm, then the final contact report, and returns
//! an error if the cable ever entered the peg or does not end pressed against it.

use std::sync::Arc;

use dlo_rod::contact::{BarrierParams, ContactSet, Obstacle};
use dlo_rod::{End, HeldEnds, Rod, RodParams};
use nalgebra::{Isometry3, Point3, Vector3};

/// Cable length (mm).
const LENGTH: f64 = 100.0;
/// Cable radius (mm).
const RADIUS: f64 = 2.5;
/// Mass per length (kg / mm) and gravity (mm / s^2) of the shipped scenes.
const LINEAR_DENSITY: f64 = 0.0238;
const GRAVITY: f64 = 981.0;
/// Height of both grippers (mm).
const Z: f64 = 40.0;
/// Distance between the grippers (mm): 10 mm less than the cable, so it hangs slack.
const SPAN: f64 = 90.0;
/// The peg: axis at (45, 15), radius 4, from z = -60 to z = 100 (taller than the
/// hanging cable is deep).
const PEG: (f64, f64, f64) = (45.0, 15.0, 4.0);

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let params = RodParams::new(LENGTH, 41, RADIUS, 1.5e4)
        .with_held_ends(HeldEnds::BOTH)
        .with_poisson_ratio(0.5)
        .with_linear_density(LINEAR_DENSITY)
        .with_gravity(Vector3::new(0.0, 0.0, -GRAVITY));

    // The obstacles, as one contact term. The barrier is tuned to the cable: it
    // acts within 5 % of a radius of the peg, stiff enough to carry a node's weight.
    let barrier = BarrierParams::for_cable(RADIUS, LINEAR_DENSITY * GRAVITY, params.edge_length())?;
    let peg = Obstacle::peg("peg", Point3::new(PEG.0, PEG.1, -60.0), PEG.2, 160.0, false)?;
    let contacts = Arc::new(ContactSet::new(RADIUS, barrier, vec![peg])?);

    // A straight cable along +x; the start clamped where it is, the end gripper
    // brought 10 mm closer so the cable hangs slack under its weight.
    let mut rod = Rod::straight(params, Point3::new(0.0, 0.0, Z), Vector3::x())?;
    rod.add_shared_term(contacts.clone());
    rod.clamp(End::Start, Isometry3::translation(0.0, 0.0, Z))?;
    rod.solve_to(&[(End::End, Isometry3::translation(SPAN, 0.0, Z))])?;
    let lowest = rod
        .nodes()
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    println!(
        "the cable hangs {:.1} mm deep between the grippers\n",
        Z - lowest
    );

    println!(
        "{:>6} {:>12} {:>9} {:>22}",
        "y (mm)", "gap (mm)", "touching", "peg force on cable"
    );
    let mut smallest_gap = f64::INFINITY;
    for step in 1..=25 {
        let y = step as f64;
        // Both grippers move together; solve_to splits the move into small increments
        // and finds the equilibrium after each (warm-started from the last one).
        rod.solve_to(&[
            (End::Start, Isometry3::translation(0.0, y, Z)),
            (End::End, Isometry3::translation(SPAN, y, Z)),
        ])?;
        let report = contacts.report(rod.nodes())?;
        let gap = report.min_gap.unwrap_or(f64::INFINITY);
        smallest_gap = smallest_gap.min(gap);
        if step % 5 == 0 {
            let touching = report.contacts.iter().filter(|c| c.touching).count();
            let f = report.force_per_obstacle[0];
            println!(
                "{y:>6.0} {gap:>12.3e} {touching:>9} ({:>6.1}, {:>6.1}, {:>6.1})",
                f.x, f.y, f.z
            );
        }
    }

    let report = contacts.report(rod.nodes())?;
    let peg = &report.obstacles[0];
    println!("\nfinal contact report for `{}`:", peg.name);
    println!(
        "  min gap {:.3e} mm at {:?}, touching: {}, force {:.1?}",
        peg.min_gap.unwrap_or(f64::NAN),
        peg.closest,
        peg.touching,
        peg.force.as_slice()
    );
    for c in report.contacts.iter().filter(|c| c.touching) {
        println!(
            "  {:?}: gap {:.3e} mm, at ({:.2}, {:.2}, {:.2}), force {:.2}",
            c.element,
            c.gap,
            c.point.x,
            c.point.y,
            c.point.z,
            c.force.norm()
        );
    }
    println!("smallest gap over the drag: {smallest_gap:.3e} mm");

    // What the example promises: the cable never entered the peg, and ends pressed
    // against it, pushed back against the drag (-y).
    if !(smallest_gap > 0.0) {
        return Err(format!("the cable entered the peg: gap {smallest_gap}").into());
    }
    if !(peg.touching && peg.force.y < 0.0) {
        return Err(format!("the cable is not pressed against the peg: {peg:?}").into());
    }
    Ok(())
}
