//! Unit tests of the linear algebra: the packed storage against dense sums and
//! bit for bit against a scalar loop on every SIMD unit, the kernels against
//! dense products, the eigensolvers and Lanczos against known spectra.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};

use super::eigen::SymEig;
use super::kernels;
use super::lanczos::{Lanczos, tridiagonal_largest};
use super::packed::{BATCH, BLOCK, PackedSym};
use super::{llt_solve_in_place, sym_lower_matvec};

#[test]
fn packed_updates_match_dense() {
    let n = 13;
    let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
    let z: Vec<f64> = (0..n).map(|i| (i as f64 * 1.3).cos()).collect();
    let mut p = PackedSym::zeros(n);
    p.add_outer(&x);
    p.add_outer(&z);
    p.add_sub_outer(&x, &z);
    p.flush();
    for i in 0..n {
        for j in 0..n {
            let want = 2.0 * x[i] * x[j];
            assert!((p.get(i, j) - want).abs() < 1e-14, "({i},{j})");
        }
    }
    let mut dense = Mat::<f64>::zeros(n, n);
    p.unpack_lower(&mut dense);
    let mut q = PackedSym::zeros(n);
    q.pack_lower(&dense);
    assert_eq!(p.as_slice(), q.as_slice());
}

#[test]
fn batched_updates_match_dense_sums() {
    // 37 signed terms: several automatic flushes and a partial last batch;
    // sizes on both sides of the block edges.
    for n in [1usize, 3, 7, 8, 9, 16, 17, 29, 64] {
        let mut p = PackedSym::zeros(n);
        let mut dense = vec![0.0; n * n];
        for t in 0..37 {
            let x: Vec<f64> = (0..n)
                .map(|i| ((i * 13 + t * 7) as f64 * 0.37).sin())
                .collect();
            let sign = if t % 3 == 0 { -1.0 } else { 1.0 };
            if sign > 0.0 {
                p.add_outer(&x);
            } else {
                p.queue(&x, -1.0);
            }
            for i in 0..n {
                for j in 0..n {
                    dense[i * n + j] += sign * x[i] * x[j];
                }
            }
        }
        p.flush();
        for i in 0..n {
            for j in 0..n {
                assert!(
                    (p.get(i, j) - dense[i * n + j]).abs() < 1e-12,
                    "n = {n} ({i},{j})"
                );
            }
        }
    }
}

/// Seeded pseudo-random values in [-1, 1) for the kernel tests.
fn values(seed: u64, len: usize) -> Vec<f64> {
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    (0..len)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        })
        .collect()
}

/// Queues `terms` in groups of `group` (at most BATCH) and flushes each
/// group with `kernel`.
fn apply(
    p: &mut PackedSym,
    terms: &[(Vec<f64>, f64)],
    group: usize,
    kernel: kernels::PackedBatchFn,
) {
    assert!((1..=BATCH).contains(&group));
    for chunk in terms.chunks(group) {
        for (x, sign) in chunk {
            p.stage(x, *sign);
        }
        p.flush_with(kernel);
    }
}

fn signed_terms(n: usize, count: usize, seed: u64) -> Vec<(Vec<f64>, f64)> {
    (0..count)
        .map(|t| {
            // Magnitudes over several decades make rounding visible.
            let scale = 10f64.powi((t % 7) as i32 - 3);
            let x = values(seed + t as u64, n)
                .iter()
                .map(|v| v * scale)
                .collect();
            (x, if t % 3 == 1 { -1.0 } else { 1.0 })
        })
        .collect()
}

#[test]
fn packed_batch_is_one_fma_per_term_in_queue_order() {
    // The documented rounding: every entry is fma(σ x_j, x_i, s) per term,
    // in order. Checked bit for bit against a scalar loop, for every SIMD
    // unit the CPU has (wide, AVX2, scalar) and several batch cuts.
    for n in [1usize, 2, 5, 8, 13, 24, 40, 255] {
        let terms = signed_terms(n, 37, 100 + n as u64);
        let start = values(7 + n as u64, n * n);
        let mut dense = Mat::<f64>::zeros(n, n);
        for j in 0..n {
            for i in j..n {
                dense[(i, j)] = start[i * n + j];
            }
        }
        let mut want = dense.clone();
        for (x, sign) in &terms {
            for j in 0..n {
                for i in j..n {
                    want[(i, j)] = (sign * x[j]).mul_add(x[i], want[(i, j)]);
                }
            }
        }
        let kernels: [(&str, kernels::PackedBatchFn); 3] = [
            ("wide", kernels::packed_batch),
            ("narrow", kernels::packed_batch_narrow),
            ("scalar", kernels::packed_batch_scalar),
        ];
        for (name, kernel) in kernels {
            for group in [1, 5, BATCH] {
                let mut p = PackedSym::zeros(n);
                p.pack_lower(&dense);
                apply(&mut p, &terms, group, kernel);
                for j in 0..n {
                    for i in j..n {
                        assert_eq!(
                            p.get(i, j).to_bits(),
                            want[(i, j)].to_bits(),
                            "n = {n}, {name}, group {group}, ({i}, {j})"
                        );
                    }
                    // The mirrored upper entries of the diagonal block.
                    for i in (j / BLOCK) * BLOCK..j {
                        assert_eq!(p.get_mirror(i, j).to_bits(), p.get(j, i).to_bits());
                    }
                }
                // Padding rows stay zero.
                let mut q = PackedSym::zeros(n);
                let mut full = Mat::<f64>::zeros(n, n);
                p.unpack_lower(&mut full);
                q.pack_lower(&full);
                assert_eq!(p.as_slice(), q.as_slice(), "n = {n}, {name}");
            }
        }
    }
}

#[test]
fn symmetric_matvec_matches_a_dense_product() {
    for n in [1usize, 3, 4, 5, 8, 13, 64, 255] {
        let v = values(n as u64, n * n);
        let a = Mat::<f64>::from_fn(n, n, |i, j| v[i.max(j) * n + i.min(j)]);
        let x = values(3 + n as u64, n);
        let mut y = vec![f64::NAN; n];
        // Only the lower triangle may be read.
        let mut lower = a.clone();
        for j in 0..n {
            for i in 0..j {
                lower[(i, j)] = f64::NAN;
            }
        }
        sym_lower_matvec(&lower, &x, &mut y);
        for i in 0..n {
            let want: f64 = (0..n).map(|j| a[(i, j)] * x[j]).sum();
            assert!(
                (y[i] - want).abs() < 1e-13 * (1.0 + want.abs()),
                "n = {n}, row {i}"
            );
        }
    }
}

#[test]
fn llt_solve_inverts_the_factorised_matrix() {
    for n in [1usize, 2, 3, 4, 5, 7, 8, 30, 255] {
        let b = Mat::<f64>::from_fn(n + 3, n, |i, j| values((i * 1000 + j) as u64, 1)[0]);
        let mut g = Mat::<f64>::zeros(n, n);
        matmul(
            g.as_mut(),
            Accum::Replace,
            b.transpose(),
            b.as_ref(),
            1.0,
            Par::Seq,
        );
        let mut eig = SymEig::new(n);
        let mut l = g.clone();
        for j in 0..n {
            for i in 0..j {
                l[(i, j)] = f64::NAN; // only the lower triangle may be read
            }
        }
        eig.cholesky_factor(&mut l).unwrap();
        let inv_diag: Vec<f64> = (0..n).map(|j| 1.0 / l[(j, j)]).collect();
        let x = values(99 + n as u64, n);
        let mut got = x.clone();
        llt_solve_in_place(&l, &inv_diag, &mut got);
        // (L Lᵀ) got = x, checked through the original matrix.
        let mut back = vec![0.0; n];
        sym_lower_matvec(&g, &got, &mut back);
        for i in 0..n {
            assert!(
                (back[i] - x[i]).abs() < 1e-9,
                "n = {n}, row {i}: {} vs {}",
                back[i],
                x[i]
            );
        }
    }
}

#[test]
fn tridiagonal_largest_matches_the_eigensolver() {
    for m in [1usize, 2, 3, 6, 17, 40] {
        let a = values(m as u64, m);
        let b = values(50 + m as u64, m.saturating_sub(1));
        let t = Mat::<f64>::from_fn(m, m, |i, j| {
            if i == j {
                a[i]
            } else if i == j + 1 {
                b[j]
            } else if j == i + 1 {
                b[i]
            } else {
                0.0
            }
        });
        let mut e = SymEig::new(m);
        e.compute(t.as_ref(), "test").unwrap();
        let got = tridiagonal_largest(&a, &b);
        assert!(
            (got - e.value(m - 1)).abs() < 1e-14,
            "m = {m}: {got} vs {}",
            e.value(m - 1)
        );
    }
}

#[test]
fn lanczos_finds_the_largest_eigenvalue() {
    // A known spectrum with a cluster at the top, in a random basis.
    for n in [1usize, 2, 10, 100] {
        let basis = Mat::<f64>::from_fn(n, n, |i, j| values((i * 7919 + j) as u64, 1)[0]);
        let q = basis.qr().compute_Q();
        let spectrum: Vec<f64> = (0..n).map(|i| 1.0 + 0.01 * i as f64).collect();
        let mut a = Mat::<f64>::zeros(n, n);
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    a[(i, j)] += q[(i, k)] * spectrum[k] * q[(j, k)];
                }
            }
        }
        let mut lz = Lanczos::new(n);
        let got = lz
            .largest(1e-12, |x, y| sym_lower_matvec(&a, x, y))
            .unwrap();
        let want = spectrum[n - 1];
        assert!(
            (got - want).abs() < 1e-9 * want,
            "n = {n}: {got} vs {want} after {} steps",
            lz.steps
        );
        assert!(
            got <= want * (1.0 + 1e-12),
            "a Ritz value never exceeds λ_max"
        );
    }
    // A multiple of the identity: the Krylov space is invariant after one
    // step, and the estimate is exact.
    let a = Mat::<f64>::from_fn(20, 20, |i, j| if i == j { 3.0 } else { 0.0 });
    let mut lz = Lanczos::new(20);
    let got = lz
        .largest(1e-12, |x, y| sym_lower_matvec(&a, x, y))
        .unwrap();
    assert!(
        (got - 3.0).abs() < 1e-14 && lz.steps == 1,
        "{got} in {} steps",
        lz.steps
    );
    // A non-finite operator output is refused.
    assert!(lz.largest(1e-12, |_, y| y.fill(f64::NAN)).is_none());
    // So is a non-positive operator.
    assert!(
        lz.largest(1e-12, |x, y| y.iter_mut().zip(x).for_each(|(y, x)| *y = -x))
            .is_none()
    );
}

#[test]
fn jacobi_converges_in_few_sweeps_on_badly_scaled_input() {
    let n = 4;
    let scales = [1.0, 0.7, 1.3, 200.0];
    let mut a = Mat::<f64>::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            let c = if i == j {
                1.0
            } else {
                0.3 * ((i + 2 * j) as f64).sin() * 0.5
            };
            a[(i, j)] = c * scales[i] * scales[j];
        }
    }
    for i in 0..n {
        for j in 0..i {
            a[(j, i)] = a[(i, j)];
        }
    }
    let mut e = SymEig::new(n);
    e.compute(a.as_ref(), "test").unwrap();
    assert!(e.sweeps <= 8, "{} sweeps", e.sweeps);
}

#[test]
fn eigensolver_reconstructs() {
    for n in [1, 2, 4, 6, 16, 17, 40] {
        eigensolver_case(n);
    }
}

#[test]
fn jacobi_handles_rank_deficient_and_diagonal_input() {
    for (n, rank) in [(4, 1), (4, 0), (6, 3)] {
        let mut a = Mat::<f64>::zeros(n, n);
        for r in 0..rank {
            let x: Vec<f64> = (0..n).map(|i| ((i + 3 * r) as f64 * 0.9).sin()).collect();
            for i in 0..n {
                for j in 0..n {
                    a[(i, j)] += x[i] * x[j];
                }
            }
        }
        let mut e = SymEig::new(n);
        e.compute(a.as_ref(), "test").unwrap();
        for i in 0..n - rank {
            assert!(e.value(i).abs() < 1e-14, "{n} {rank}: {}", e.value(i));
        }
        // Orthonormal eigenvectors.
        for i in 0..n {
            for j in 0..n {
                let d: f64 = (0..n).map(|k| e.vectors[(k, i)] * e.vectors[(k, j)]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-13);
            }
        }
    }
}

fn eigensolver_case(n: usize) {
    let mut a = Mat::<f64>::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            a[(i, j)] = 1.0 / (1.0 + i as f64 + j as f64) + if i == j { 0.1 } else { 0.0 };
        }
    }
    let mut e = SymEig::new(n);
    e.compute(a.as_ref(), "test").unwrap();
    for i in 0..n {
        for j in 0..n {
            let mut s = 0.0;
            for k in 0..n {
                s += e.vectors[(i, k)] * e.value(k) * e.vectors[(j, k)];
            }
            assert!((s - a[(i, j)]).abs() < 1e-13, "n = {n}");
        }
    }
    for k in 1..n {
        assert!(e.value(k) >= e.value(k - 1));
    }
}
