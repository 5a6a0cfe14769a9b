//! Finite-difference checks of every built-in energy term against `E(q; q0)`.

use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::reference::{M8, V8, local_to_stencil};
use super::*;
use crate::band::BandMatrix;

struct Setup {
    model: Model,
    base: State,
    frames: Vec<Frame>,
}

fn random_unit(rng: &mut ChaCha8Rng) -> V3 {
    loop {
        let v = V3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

fn random_setup(seed: u64, n: usize) -> Setup {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let ne = n - 1;
    let mut x = vec![Point3::origin(); n];
    let mut t = random_unit(&mut rng);
    for j in 0..ne {
        t = (t + random_unit(&mut rng) * 0.7).normalize();
        x[j + 1] = x[j] + t * rng.random_range(0.7..1.3);
    }
    let mut d1 = Vec::new();
    let mut theta = Vec::new();
    for j in 0..ne {
        let tj = (x[j + 1] - x[j]).normalize();
        let r = random_unit(&mut rng);
        d1.push((r - tj * r.dot(&tj)).normalize());
        theta.push(rng.random_range(-3.0..3.0));
    }
    let mut state = State {
        x,
        theta,
        d1,
        twist: vec![0.0; n],
    };
    let mut frames = vec![Frame::default(); ne];
    base_frames(&state, &mut frames);
    for i in 1..ne {
        let k: i32 = rng.random_range(-1..=1);
        state.twist[i] = raw_twist(&frames[i - 1], &frames[i]) + std::f64::consts::TAU * k as f64;
    }
    let rest_len: Vec<f64> = (0..ne).map(|_| rng.random_range(0.8..1.2)).collect();
    let mut vor_len = vec![0.0; n];
    for i in 1..ne {
        vor_len[i] = 0.5 * (rest_len[i - 1] + rest_len[i]);
    }
    let model = Model {
        rest_len,
        vor_len,
        mass: (0..n).map(|_| rng.random_range(0.1..1.0)).collect(),
        kappa_bar: (0..n)
            .map(|_| [rng.random_range(-0.4..0.4), rng.random_range(-0.4..0.4)])
            .collect(),
        twist_bar: (0..n).map(|_| rng.random_range(-0.3..0.3)).collect(),
        ea: 3.0,
        ei: [1.3, 0.6],
        gj: 0.8,
        gravity: random_unit(&mut rng) * 2.0,
    };
    Setup {
        model,
        base: state,
        frames,
    }
}

fn energy_at(s: &Setup, parts: Parts, q: &[f64]) -> f64 {
    let n = s.base.x.len();
    let ne = n - 1;
    let mut x = s.base.x.clone();
    let mut theta = s.base.theta.clone();
    for i in 0..n {
        x[i] = Point3::new(q[4 * i], q[4 * i + 1], q[4 * i + 2]);
    }
    for j in 0..ne {
        theta[j] = q[4 * j + 3];
    }
    let mut fr = vec![Frame::default(); ne];
    let mut tw = vec![0.0; n];
    energy_trial(
        &s.model, parts, &s.base, &s.frames, &x, &theta, &mut fr, &mut tw,
    )
    .expect("admissible")
}

fn base_q(s: &Setup) -> Vec<f64> {
    let n = s.base.x.len();
    let mut q = vec![0.0; 4 * n - 1];
    for i in 0..n {
        for k in 0..3 {
            q[4 * i + k] = s.base.x[i][k];
        }
        if i + 1 < n {
            q[4 * i + 3] = s.base.theta[i];
        }
    }
    q
}

/// Energy, gradient and band Hessian of `parts` assembled at the base of `s`.
fn assembled(s: &Setup, parts: Parts) -> (f64, Vec<f64>, BandMatrix) {
    let nd = 4 * s.base.x.len() - 1;
    let (mut grad, mut hess) = (vec![0.0; nd], BandMatrix::new(nd, 10));
    let e = assemble(
        &s.model,
        parts,
        &s.base,
        &s.frames,
        &mut grad,
        Some(&mut hess),
    );
    (e, grad, hess)
}

fn check_part(seed: u64, parts: Parts, name: &str) {
    let s = random_setup(seed, 7);
    let nd = 4 * s.base.x.len() - 1;
    let (_, grad, hess) = assembled(&s, parts);
    let q0 = base_q(&s);
    // Energy consistency at the base point (gravity is relative, so zero there).
    let e_base = energy_at(&s, parts, &q0);
    let mut g0 = vec![0.0; nd];
    let e_asm = assemble(&s.model, parts, &s.base, &s.frames, &mut g0, None);
    assert!(
        (e_base - e_asm).abs() <= 1e-12 * (1.0 + e_asm.abs()),
        "{name}: energy {e_base} vs {e_asm}"
    );
    // Gradient.
    let h = 1e-6;
    let mut gmax: f64 = 0.0;
    let mut gerr: f64 = 0.0;
    for i in 0..nd {
        let mut qp = q0.clone();
        qp[i] += h;
        let mut qm = q0.clone();
        qm[i] -= h;
        let fd = (energy_at(&s, parts, &qp) - energy_at(&s, parts, &qm)) / (2.0 * h);
        gmax = gmax.max(grad[i].abs());
        gerr = gerr.max((fd - grad[i]).abs());
    }
    assert!(gmax > 1e-3, "{name}: trivial gradient");
    assert!(
        gerr <= 1e-6 * gmax,
        "{name}: gradient error {gerr:e} (max {gmax:e})"
    );
    // The gradient-only path (closed-form curvature gradients) equals the general one.
    let path_err = g0
        .iter()
        .zip(grad.iter())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        path_err <= 1e-12 * gmax,
        "{name}: gradient-only path differs by {path_err:e} (max {gmax:e})"
    );
    // Hessian by the 4-point second difference of E(q; q0).
    let h = 2e-4;
    let mut hmax: f64 = 0.0;
    let mut herr: f64 = 0.0;
    let mut worst = (0, 0, 0.0, 0.0);
    for i in 0..nd {
        for j in 0..=i {
            let ev = |si: f64, sj: f64| {
                let mut q = q0.clone();
                q[i] += si * h;
                q[j] += sj * h;
                energy_at(&s, parts, &q)
            };
            let fd =
                (ev(1.0, 1.0) - ev(1.0, -1.0) - ev(-1.0, 1.0) + ev(-1.0, -1.0)) / (4.0 * h * h);
            let an = hess.get(i, j);
            hmax = hmax.max(an.abs());
            let err = (fd - an).abs();
            if err > herr {
                herr = err;
                worst = (i, j, fd, an);
            }
        }
    }
    if parts.gravity && !parts.stretch {
        assert!(hmax == 0.0);
        assert!(herr < 1e-6, "{name}: gravity Hessian error {herr}");
        return;
    }
    assert!(hmax > 1e-3, "{name}: trivial Hessian");
    assert!(
        herr <= 1e-5 * hmax,
        "{name}: Hessian error {herr:e} (max {hmax:e}) worst {worst:?}"
    );
}

const STRETCH: Parts = Parts {
    stretch: true,
    bend: false,
    twist: false,
    gravity: false,
};
const BEND: Parts = Parts {
    stretch: false,
    bend: true,
    twist: false,
    gravity: false,
};
const TWIST: Parts = Parts {
    stretch: false,
    bend: false,
    twist: true,
    gravity: false,
};
const GRAVITY: Parts = Parts {
    stretch: false,
    bend: false,
    twist: false,
    gravity: true,
};

#[test]
fn stretch_gradient_and_hessian_match_finite_differences() {
    for seed in 0..3 {
        check_part(seed, STRETCH, "stretch");
    }
}

#[test]
fn bend_gradient_and_hessian_match_finite_differences() {
    for seed in 0..3 {
        check_part(seed, BEND, "bend");
    }
}

#[test]
fn twist_gradient_and_hessian_match_finite_differences() {
    for seed in 0..3 {
        check_part(seed, TWIST, "twist");
    }
}

#[test]
fn gravity_gradient_and_hessian_match_finite_differences() {
    check_part(0, GRAVITY, "gravity");
}

#[test]
fn total_gradient_and_hessian_match_finite_differences() {
    check_part(11, Parts::ALL, "all");
}

#[test]
fn stencil_scatter_equals_dense_map() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut g8 = V8::zeros();
    let mut h8 = M8::zeros();
    for r in 0..8 {
        g8[r] = rng.random_range(-1.0..1.0);
        for c in 0..=r {
            let v = rng.random_range(-1.0..1.0);
            h8[(r, c)] = v;
            h8[(c, r)] = v;
        }
    }
    let (g11, h11) = local_to_stencil(&g8, &h8);
    let nd = 4 * 5 - 1;
    let mut grad = vec![0.0; nd];
    let mut band = BandMatrix::new(nd, 10);
    let mut lower = Lower8::default();
    for r in 0..8 {
        for c in 0..=r {
            lower.0[r][c] = h8[(r, c)];
        }
    }
    scatter_gradient(2, &<[f64; 8]>::from(g8), 0, &mut grad);
    scatter_hessian(2, &lower, 0, &mut band);
    for p in 0..11 {
        assert!((grad[4 + p] - g11[p]).abs() < 1e-14);
        for q in 0..11 {
            assert!(
                (band.get(4 + p, 4 + q) - h11[(p, q)]).abs() < 1e-14,
                "({p},{q})"
            );
        }
    }
}

#[test]
fn every_energy_term_is_invariant_under_rigid_motions() {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    for seed in 20..23 {
        let s = random_setup(seed, 8);
        let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
        let axis = nalgebra::Unit::new_normalize(random_unit(&mut rng));
        let m = Isometry3::from_parts(
            Translation3::new(3.0, -1.0, 2.0),
            UnitQuaternion::from_axis_angle(&axis, rng.random_range(0.5..3.0)),
        );
        let mut moved = s.base.clone();
        for p in moved.x.iter_mut() {
            *p = m * *p;
        }
        for d in moved.d1.iter_mut() {
            *d = m.rotation * *d;
        }
        let mut mm = s.model.clone();
        mm.gravity = m.rotation * s.model.gravity;
        let mut frames = vec![Frame::default(); moved.theta.len()];
        base_frames(&moved, &mut frames);
        for parts in [STRETCH, BEND, TWIST] {
            let mut g = vec![0.0; 4 * 8 - 1];
            let e0 = assemble(&s.model, parts, &s.base, &s.frames, &mut g, None);
            let e1 = assemble(&mm, parts, &moved, &frames, &mut g, None);
            assert!(e0 > 1e-3, "{parts:?}: trivial energy");
            assert!((e0 - e1).abs() < 1e-12 * e0, "{parts:?}: {e0} vs {e1}");
        }
        // Gravity: -Σ m g·x changes only by the constant -Σ m g·translation.
        let g0 = gravity_energy_abs(&s.model, &s.base.x);
        let g1 = gravity_energy_abs(&mm, &moved.x);
        let shift: f64 = -s.model.mass.iter().sum::<f64>() * mm.gravity.dot(&m.translation.vector);
        assert!((g1 - g0 - shift).abs() < 1e-12 * (1.0 + g0.abs()));
    }
}

/// The stencils of `s` with the given energies: stencil `i` for `i` in `1..N - 1`.
fn stencil_at(s: &Setup, bend: bool, twist: bool, i: usize) -> Stencil<'_> {
    Stencil {
        model: &s.model,
        i,
        fa: &s.frames[i - 1],
        fb: &s.frames[i],
        theta: [s.base.theta[i - 1], s.base.theta[i]],
        mu: s.base.twist[i],
        bend,
        twist,
    }
}

#[test]
fn paired_stencil_hessians_and_gradients_are_bit_identical_to_single_ones() {
    for seed in 30..34 {
        let s = random_setup(seed, 24);
        for (bend, twist) in [(true, false), (false, true), (true, true)] {
            let (mut g2, mut h2) = ([F2::default(); 8], Lower8::<F2>::default());
            for i in 1..s.frames.len() - 1 {
                let pair = [
                    stencil_at(&s, bend, twist, i),
                    stencil_at(&s, bend, twist, i + 1),
                ];
                let e2 = pair[0].hessian_pair(&pair[1], &mut g2, &mut h2);
                let mut g2g = [F2::default(); 8];
                let e2g = pair[0].gradient_pair(&pair[1], &mut g2g);
                for (k, stencil) in pair.iter().enumerate() {
                    let (e, g, h) = stencil.hessian();
                    let (eg, gg) = stencil.gradient();
                    let at_g = format!("seed {seed} ({bend}, {twist}) stencil {} lane {k}", i + k);
                    assert_eq!(
                        e2g.lane(k).to_bits(),
                        eg.to_bits(),
                        "{at_g}: gradient's energy"
                    );
                    for r in 0..8 {
                        assert_eq!(
                            g2g[r].lane(k).to_bits(),
                            gg[r].to_bits(),
                            "{at_g}: gradient {r}"
                        );
                    }
                    let at = format!("seed {seed} ({bend}, {twist}) stencil {} lane {k}", i + k);
                    assert!(e != 0.0, "{at}: trivial energy");
                    assert_eq!(e2.lane(k).to_bits(), e.to_bits(), "{at}: energy");
                    for r in 0..8 {
                        assert_eq!(g2[r].lane(k).to_bits(), g[r].to_bits(), "{at}: g[{r}]");
                        for c in 0..8 {
                            let (a, b) = (h2.0[r][c].lane(k), h.0[r][c]);
                            assert_eq!(a.to_bits(), b.to_bits(), "{at}: H[{r}][{c}] {a} vs {b}");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn assembly_with_paired_stencils_is_bit_identical_to_single_stencils() {
    // An even (22) and an odd (23) number of interior nodes.
    for (seed, n) in [(40, 24), (41, 25)] {
        let s = random_setup(seed, n);
        let nd = 4 * n - 1;
        for (bend, twist) in [(true, false), (false, true), (true, true)] {
            let parts = Parts {
                stretch: false,
                bend,
                twist,
                gravity: false,
            };
            let (e, grad, hess) = assembled(&s, parts);
            // One stencil at a time, in order.
            let (mut grad1, mut hess1) = (vec![0.0; nd], BandMatrix::new(nd, 10));
            let mut e1 = 0.0;
            for i in 1..n - 1 {
                let (e, g8, h8) = stencil_at(&s, bend, twist, i).hessian();
                e1 += e;
                scatter_gradient(i, &g8, 0, &mut grad1);
                scatter_hessian(i, &h8, 0, &mut hess1);
            }
            let at = format!("n {n} ({bend}, {twist})");
            assert_eq!(e.to_bits(), e1.to_bits(), "{at}: energy");
            // The gradient-only assembly (paired gradients) against single ones.
            let (mut grad2, mut grad3) = (vec![0.0; nd], vec![0.0; nd]);
            let e2 = assemble(&s.model, parts, &s.base, &s.frames, &mut grad2, None);
            let mut e3 = 0.0;
            for i in 1..n - 1 {
                let (e, g8) = stencil_at(&s, bend, twist, i).gradient();
                e3 += e;
                scatter_gradient(i, &g8, 0, &mut grad3);
            }
            assert_eq!(e2.to_bits(), e3.to_bits(), "{at}: gradient-only energy");
            for r in 0..nd {
                assert_eq!(
                    grad2[r].to_bits(),
                    grad3[r].to_bits(),
                    "{at}: gradient-only {r}"
                );
            }
            for r in 0..nd {
                assert_eq!(grad[r].to_bits(), grad1[r].to_bits(), "{at}: gradient {r}");
                for c in r.saturating_sub(10)..=r {
                    let (a, b) = (hess.get(r, c), hess1.get(r, c));
                    assert_eq!(a.to_bits(), b.to_bits(), "{at}: H[{r}][{c}]");
                }
            }
        }
    }
}

#[test]
fn hinted_base_frames_equal_the_plain_ones_bitwise() {
    let s = random_setup(50, 12);
    let ne = s.base.theta.len();
    let mut plain = vec![Frame::default(); ne];
    base_frames(&s.base, &mut plain);
    // A hint with every other angle changed (its sines and cosines must not be taken),
    // and an output holding stale frames of other angles.
    let mut other = s.base.clone();
    for (j, t) in other.theta.iter_mut().enumerate() {
        if j % 2 == 1 {
            *t += 0.3;
        }
    }
    let mut hint = vec![Frame::default(); ne];
    base_frames(&other, &mut hint);
    let mut out = vec![Frame::default(); ne];
    let mut stale = s.base.clone();
    stale.theta.iter_mut().for_each(|t| *t -= 0.7);
    base_frames(&stale, &mut out);
    base_frames_hinted(&s.base, &mut out, &hint);
    let hits = (0..ne).filter(|j| j % 2 == 0).count();
    assert!(hits > 0 && hits < ne);
    for j in 0..ne {
        assert_eq!(out[j], plain[j], "edge {j}");
        let (a, b) = (out[j].m1, plain[j].m1);
        assert!(
            (0..3).all(|k| a[k].to_bits() == b[k].to_bits()),
            "edge {j}: m1 bits"
        );
    }
    // And from the output's own frames, with no hint.
    base_frames_hinted(&s.base, &mut out, &[]);
    assert_eq!(out, plain);
}
