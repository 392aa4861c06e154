//! Benchmarks of the dense kernel at the sizes the critics use (`cargo bench -p nac-linalg`).
//!
//! The Sherman–Morrison update and the recursive solve are the per-step work of the
//! recursive LSTD-Q critic (O(d²)); the in-place LU is the exact critic's solve (O(d³)); the
//! faer-backed [`Lu`] is the checked solve used off the hot path.

use divan::{Bencher, black_box};
use nac_linalg::{Lu, Matrix, RecursiveInverse, SolveOptions, lu_solve_in_place};
use rand::RngExt;
use rand_pcg::Pcg64;

fn main() {
    divan::main();
}

fn random_vec(rng: &mut Pcg64, len: usize) -> Vec<f64> {
    (0..len).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// A well-conditioned `d × d` matrix: `d·I` plus entries in `(−1, 1)`.
fn well_conditioned(rng: &mut Pcg64, d: usize) -> Vec<f64> {
    let mut a = random_vec(rng, d * d);
    for i in 0..d {
        a[i * d + i] += d as f64;
    }
    a
}

/// A pool of update vectors cycled through, so every update sees fresh-looking data.
struct Pool {
    us: Vec<Vec<f64>>,
    vs: Vec<Vec<f64>>,
    next: usize,
}

impl Pool {
    fn new(d: usize) -> Self {
        let mut rng = Pcg64::new(d as u128, 1);
        let us = (0..64).map(|_| random_vec(&mut rng, d)).collect();
        let vs = (0..64).map(|_| random_vec(&mut rng, d)).collect();
        Self { us, vs, next: 0 }
    }

    fn take(&mut self) -> (&[f64], &[f64]) {
        let k = self.next;
        self.next = (k + 1) % self.us.len();
        (&self.us[k], &self.vs[k])
    }
}

/// `A ← A + uvᵀ` with the Sherman–Morrison inverse update (the recursive critic's step).
#[divan::bench(args = [16, 64, 256])]
fn sherman_morrison_update(bencher: Bencher, d: usize) {
    let mut inv = RecursiveInverse::new(d, 1.0).unwrap();
    let mut pool = Pool::new(d);
    bencher.bench_local(move || {
        let (u, v) = pool.take();
        black_box(inv.rank_one_update(u, v)).ok();
    });
}

/// `x = A⁻¹b` from the maintained inverse.
#[divan::bench(args = [16, 64, 256])]
fn recursive_solve(bencher: Bencher, d: usize) {
    let inv = RecursiveInverse::new(d, 1.0).unwrap();
    let b = random_vec(&mut Pcg64::new(5, 5), d);
    let mut x = vec![0.0; d];
    bencher.bench_local(move || inv.solve_into(black_box(&b), &mut x));
}

/// `RecursiveInverse::rebuild`: `A⁻¹` again from the accumulated `A` by the in-place LU (the
/// recursive critic does this every `rebuild_every` samples).
#[divan::bench(args = [16, 64])]
fn recursive_rebuild(bencher: Bencher, d: usize) {
    let mut rng = Pcg64::new(8, d as u128);
    let mut r = RecursiveInverse::new(d, 1.0).unwrap();
    for _ in 0..4 * d {
        let (u, v) = (random_vec(&mut rng, d), random_vec(&mut rng, d));
        r.rank_one_update(&u, &v).ok();
    }
    bencher.bench_local(move || black_box(r.rebuild()).ok());
}

/// The allocation-free in-place LU solve (the exact critic's per-request solve).
#[divan::bench(args = [16, 64])]
fn lu_in_place(bencher: Bencher, d: usize) {
    let mut rng = Pcg64::new(7, d as u128);
    let a0 = well_conditioned(&mut rng, d);
    let b0 = random_vec(&mut rng, d);
    let (mut a, mut x) = (a0.clone(), b0.clone());
    bencher.bench_local(move || {
        a.copy_from_slice(&a0);
        x.copy_from_slice(&b0);
        black_box(lu_solve_in_place(&mut a, &mut x, d)).ok();
    });
}

/// The checked faer LU (factor, condition number, solve); allocates, off the hot path.
#[divan::bench(args = [16, 64])]
fn faer_lu_checked(bencher: Bencher, d: usize) {
    let mut rng = Pcg64::new(9, d as u128);
    let a = Matrix::from_row_major(d, d, well_conditioned(&mut rng, d)).unwrap();
    let b = random_vec(&mut rng, d);
    bencher.bench_local(move || {
        let lu = Lu::new(black_box(&a), SolveOptions::default()).unwrap();
        black_box(lu.solve(&b).unwrap());
    });
}
