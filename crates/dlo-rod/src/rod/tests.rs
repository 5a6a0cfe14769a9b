//! Unit tests of the solver's extra terms: a [`PositionTerm`]'s gradient and Hessian enter
//! the rod's exactly, and a spring on a cantilever's tip gives beam theory's deflection.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

use super::{End, Rod};
use crate::energy::base_frames;
use crate::params::RodParams;
use crate::term::{HessianSink, PositionTerm, SolverHooks};

/// A soft spring pulling node `node` to `anchor` plus a spring between `node` and `node + 1`
/// (to exercise the off-diagonal Hessian blocks).
#[derive(Debug)]
struct Springs {
    node: usize,
    anchor: Point3<f64>,
    k: f64,
    k_pair: f64,
    rest: f64,
}

impl PositionTerm for Springs {
    fn energy(&self, x: &[Point3<f64>]) -> f64 {
        let d = x[self.node] - self.anchor;
        let e = x[self.node + 1] - x[self.node];
        0.5 * self.k * d.norm_squared() + 0.5 * self.k_pair * (e.norm() - self.rest).powi(2)
    }
    fn accumulate(
        &self,
        x: &[Point3<f64>],
        grad: &mut [Vector3<f64>],
        hess: &mut dyn HessianSink,
    ) -> f64 {
        let (i, j) = (self.node, self.node + 1);
        grad[i] += (x[i] - self.anchor) * self.k;
        hess.add_block(i, i, &(Matrix3::identity() * self.k));
        let e = x[j] - x[i];
        let l = e.norm();
        let t = e / l;
        let f = t * (self.k_pair * (l - self.rest));
        grad[j] += f;
        grad[i] -= f;
        let tt = t * t.transpose();
        let h = tt * self.k_pair + (Matrix3::identity() - tt) * (self.k_pair * (l - self.rest) / l);
        hess.add_block(i, i, &h);
        hess.add_block(j, j, &h);
        hess.add_block(i, j, &(-h));
        hess.add_block(j, i, &(-h));
        self.energy(x)
    }
}

impl SolverHooks for Springs {}

#[test]
fn position_term_enters_gradient_and_hessian_exactly() {
    let n = 6;
    let params = RodParams::new(5.0, n, 0.1, 1e3)
        .with_linear_density(0.3)
        .with_gravity(Vector3::new(0.1, 0.2, -1.0));
    let nodes: Vec<Point3<f64>> = (0..n)
        .map(|i| {
            let s = i as f64;
            Point3::new(s, 0.3 * (0.7 * s).sin(), 0.2 * s * s / 5.0)
        })
        .collect();
    let mut rod = Rod::from_nodes(params, &nodes).unwrap();
    rod.add_term(Box::new(Springs {
        node: 2,
        anchor: Point3::new(2.0, 0.5, -0.4),
        k: 7.0,
        k_pair: 3.0,
        rest: 0.6,
    }));
    rod.set_fixed();
    rod.assemble_all(true);
    let grad = rod.ws.grad.clone();
    let hess = rod.ws.hess.clone();
    let nd = grad.len();
    // Total energy E(q; q0) through the trial machinery.
    let base = rod.clone();
    let energy = |q: &[f64]| {
        let mut r = base.clone();
        base_frames(&r.state, &mut r.ws.frames);
        for i in 0..n {
            r.ws.trial.x[i] = Point3::new(q[4 * i], q[4 * i + 1], q[4 * i + 2]);
            if i + 1 < n {
                r.ws.trial.theta[i] = q[4 * i + 3];
            }
        }
        r.trial_energy().unwrap()
    };
    let mut q0 = vec![0.0; nd];
    for i in 0..n {
        for k in 0..3 {
            q0[4 * i + k] = nodes[i][k];
        }
    }
    let h = 1e-6;
    let mut gerr: f64 = 0.0;
    let mut gmax: f64 = 0.0;
    for d in 0..nd {
        let mut qp = q0.clone();
        qp[d] += h;
        let mut qm = q0.clone();
        qm[d] -= h;
        let fd = (energy(&qp) - energy(&qm)) / (2.0 * h);
        gerr = gerr.max((fd - grad[d]).abs());
        gmax = gmax.max(grad[d].abs());
    }
    assert!(gerr < 1e-6 * gmax, "gradient error {gerr} (max {gmax})");
    let h = 1e-4;
    let mut herr: f64 = 0.0;
    let mut hmax: f64 = 0.0;
    for a in 0..nd {
        for b in 0..=a {
            let ev = |sa: f64, sb: f64| {
                let mut q = q0.clone();
                q[a] += sa * h;
                q[b] += sb * h;
                energy(&q)
            };
            let fd =
                (ev(1.0, 1.0) - ev(1.0, -1.0) - ev(-1.0, 1.0) + ev(-1.0, -1.0)) / (4.0 * h * h);
            herr = herr.max((fd - hess.get(a, b)).abs());
            hmax = hmax.max(hess.get(a, b).abs());
        }
    }
    assert!(herr < 1e-5 * hmax, "Hessian error {herr} (max {hmax})");
    // Without the term the gradient differs (the hook is really used).
    let mut bare = base.clone();
    bare.clear_terms();
    bare.set_fixed();
    bare.assemble_all(false);
    assert!((bare.ws.grad[8] - grad[8]).abs() > 1.0);
}

#[test]
fn position_term_spring_on_a_cantilever_tip_matches_beam_theory() {
    // Tip spring k_s towards an anchor at height d: δ = k_s d / (k_s + 3 EI / L³).
    let n = 60;
    let r: f64 = 0.01;
    let e = 4.0 / (std::f64::consts::PI * r.powi(4)); // EI = 1
    let params = RodParams::new(1.0, n, r, e).with_held_ends(crate::HeldEnds::START);
    let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, Isometry3::identity()).unwrap();
    let (ks, d) = (5.0, 1e-3);
    #[derive(Debug)]
    struct Anchor(usize, Point3<f64>, f64);
    impl PositionTerm for Anchor {
        fn energy(&self, x: &[Point3<f64>]) -> f64 {
            0.5 * self.2 * (x[self.0] - self.1).norm_squared()
        }
        fn accumulate(
            &self,
            x: &[Point3<f64>],
            g: &mut [Vector3<f64>],
            h: &mut dyn HessianSink,
        ) -> f64 {
            g[self.0] += (x[self.0] - self.1) * self.2;
            h.add_block(self.0, self.0, &(Matrix3::identity() * self.2));
            self.energy(x)
        }
    }
    impl SolverHooks for Anchor {}
    rod.add_term(Box::new(Anchor(n - 1, Point3::new(1.0, 0.0, d), ks)));
    let rep = rod.equilibrate().unwrap();
    assert!(rep.force_residual <= rep.force_tolerance);
    let k_beam = 3.0; // 3 EI / L³
    let exact = ks * d / (ks + k_beam);
    let tip = rod.nodes()[n - 1].z;
    assert!((tip - exact).abs() < 1e-3 * exact, "tip {tip} vs {exact}");
}
