//! Run-time choice of the instruction set for the O(d²) kernels, with the same bits on
//! every path.
//!
//! The kernels (the Sherman–Morrison update of [`RecursiveInverse`](crate::RecursiveInverse),
//! its solve, the in-place LU's elimination) are written once as plain element-wise loops
//! and compiled once per instruction set through [`pulp`]: [`KernelPath::Native`] asks
//! `pulp::Arch::new()` for the best set the CPU has (AVX2 on x86-64-v3 CPUs, AVX-512 with
//! `pulp`'s `x86-v4` feature) and runs the loops compiled for it; [`KernelPath::Portable`]
//! runs the same loops compiled for the crate's baseline target (SSE2 on x86-64).
//!
//! **Why the bits are the same on every path.** Every loop is element-wise (`yᵢ ← yᵢ + a·xᵢ`,
//! `yᵢ ← yᵢ − a·xᵢ`) or a sum whose order is written out in the source; there is no
//! reduction whose order a vector width could change. Rust never reassociates floating-point
//! operations and never contracts a multiply and an add into a fused multiply-add, so each
//! element gets the same two roundings (product, then sum) whatever the vector width. The
//! cross-path tests (`sherman_morrison.rs`, `dense_lu.rs`, and `tests/kernel_paths.rs` for a
//! whole NAC run) compare the paths bit for bit.
//!
//! The path is fixed when an object is built ([`default_path`] at construction, or an
//! explicit [`KernelPath`]); the free functions of `dense_lu.rs` read it per call (one
//! atomic load).

use std::sync::atomic::{AtomicU8, Ordering};

/// Which compiled version of the kernels an object runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelPath {
    /// The loops compiled for the crate's baseline target (SSE2 on x86-64): runs anywhere.
    Portable,
    /// The loops compiled for the best instruction set found at run time (`pulp::Arch::new`).
    Native,
}

/// 0: not forced, 1: portable, 2: native.
static FORCED: AtomicU8 = AtomicU8::new(0);

/// Forces the path of objects built, and of free functions (`lu_solve_in_place`, …) called,
/// from now on (`None` restores the default, [`KernelPath::Native`]). For tests and
/// benchmarks: every path gives the same bits, so this changes speed only.
pub fn force_path(path: Option<KernelPath>) {
    let v = match path {
        None => 0,
        Some(KernelPath::Portable) => 1,
        Some(KernelPath::Native) => 2,
    };
    FORCED.store(v, Ordering::Relaxed);
}

/// The path a new object gets: the one forced by [`force_path`], else
/// [`KernelPath::Native`]. One atomic load; allocation-free.
pub fn default_path() -> KernelPath {
    match FORCED.load(Ordering::Relaxed) {
        1 => KernelPath::Portable,
        _ => KernelPath::Native,
    }
}

/// The instruction set [`KernelPath::Native`] runs on this CPU: `"avx512"`, `"avx2"` or
/// `"baseline"` (for reports).
pub fn native_instruction_set() -> &'static str {
    arch_name(pulp::Arch::new())
}

#[allow(unreachable_patterns)]
fn arch_name(arch: pulp::Arch) -> &'static str {
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    match arch {
        pulp::Arch::Scalar => "baseline",
        pulp::Arch::V3(_) => "avx2",
        _ => "avx512",
    }
    #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
    {
        let _ = arch;
        "native"
    }
}

/// The instruction set `path` actually runs on this CPU (`"baseline"`, `"avx2"`, `"avx512"`),
/// found by dispatching a probe through the same dispatcher the kernels use: what the
/// cross-path tests report as compared.
pub fn instruction_set(path: KernelPath) -> &'static str {
    arch(path).dispatch(Probe)
}

struct Probe;

impl pulp::WithSimd for Probe {
    type Output = &'static str;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> &'static str {
        let name = core::any::type_name::<S>();
        if name.ends_with("V4") || name.contains("V4<") {
            "avx512"
        } else if name.ends_with("V3") || name.contains("V3<") {
            "avx2"
        } else if name.contains("Scalar") {
            "baseline"
        } else {
            "native"
        }
    }
}

/// The `pulp` dispatcher of a path.
pub(crate) fn arch(path: KernelPath) -> pulp::Arch {
    match path {
        KernelPath::Portable => pulp::Arch::Scalar,
        KernelPath::Native => pulp::Arch::new(),
    }
}

/// `A ← A + z dᵀ` for a row-major `z.len() × d.len()` slice `a`, row by row, skipping the
/// rows with `zᵢ = 0` (LSTD-Q's accumulation, Table 1), on the [`default_path`]: each entry
/// gets `a_ij + z_i·d_j`, the same bits on every path. Allocation-free.
///
/// # Panics
///
/// When `a.len() != z.len() · d.len()`.
pub fn add_outer_product(a: &mut [f64], z: &[f64], d: &[f64]) {
    assert_eq!(a.len(), z.len() * d.len(), "add_outer_product: A must be {} x {}", z.len(), d.len());
    arch(default_path()).dispatch(OuterProduct { a, z, d });
}

struct OuterProduct<'a> {
    a: &'a mut [f64],
    z: &'a [f64],
    d: &'a [f64],
}

impl pulp::WithSimd for OuterProduct<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let n = self.d.len().max(1);
        for (row, &zi) in self.a.chunks_exact_mut(n).zip(self.z) {
            if zi != 0.0 {
                axpy(row, zi, self.d);
            }
        }
    }
}

/// Whether every entry is finite, on the [`default_path`]: `Σ 0·x_i` over eight independent
/// lanes is zero exactly when every `x_i` is finite (`0·(±∞)` and `0·NaN` are NaN, and a NaN
/// stays NaN through the sums), a branch-free loop that vectorizes.
pub(crate) fn all_finite(x: &[f64]) -> bool {
    all_finite_on(default_path(), x)
}

/// [`all_finite`] on an explicit path.
pub(crate) fn all_finite_on(path: KernelPath, x: &[f64]) -> bool {
    arch(path).dispatch(AllFinite(x))
}

struct AllFinite<'a>(&'a [f64]);

impl pulp::WithSimd for AllFinite<'_> {
    type Output = bool;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> bool {
        let (chunks, tail) = self.0.as_chunks::<8>();
        let mut acc = [0.0f64; 8];
        for c in chunks {
            for l in 0..8 {
                acc[l] += 0.0 * c[l];
            }
        }
        acc.iter().all(|&s| s == 0.0) && tail.iter().all(|v| v.is_finite())
    }
}

/// `t = mᵀ` for row-major `d × d` buffers, on a path; the small dimensions through
/// [`by_dim!`] (plain copies: the same bits on every path).
pub(crate) fn transpose_on(path: KernelPath, m: &[f64], t: &mut [f64], d: usize) {
    arch(path).dispatch(Transpose { m, t, d });
}

struct Transpose<'a> {
    m: &'a [f64],
    t: &'a mut [f64],
    d: usize,
}

impl pulp::WithSimd for Transpose<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Transpose { m, t, d } = self;
        by_dim!(d, transpose_small(m, t), transpose_general(m, t, d))
    }
}

#[inline(always)]
fn transpose_small<const D: usize>(m: &[f64], t: &mut [f64]) {
    let (m, t) = (rows::<D>(m), rows_mut::<D>(t));
    for (i, row) in m.iter().enumerate() {
        for (j, &x) in row.iter().enumerate() {
            t[j][i] = x;
        }
    }
}

#[inline(always)]
fn transpose_general(m: &[f64], t: &mut [f64], d: usize) {
    for (i, row) in m.chunks_exact(d).enumerate() {
        for (j, &x) in row.iter().enumerate() {
            t[j * d + i] = x;
        }
    }
}

/// `y += a·x`, element by element (one product, one sum per element).
#[inline(always)]
pub(crate) fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// `y −= a·x`, element by element.
#[inline(always)]
pub(crate) fn axmy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi -= a * xi;
    }
}

/// The largest dimension [`by_dim!`] sends to a small-dimension kernel.
pub(crate) const SMALL_D_MAX: usize = 16;

/// Calls `$small::<D>(args…)` when `$d` is one of `1 ..= SMALL_D_MAX` (16), else evaluates
/// `$general`: the small-dimension specialization. With `D` a constant, LLVM unrolls the
/// element-wise loops completely and keeps short vectors in registers; the operations on
/// each element, and their order, are those of the general loops (docs/kernel.md).
macro_rules! by_dim {
    ($d:expr, $small:ident($($arg:expr),* $(,)?), $general:expr) => {
        match $d {
            1 => $small::<1>($($arg),*),
            2 => $small::<2>($($arg),*),
            3 => $small::<3>($($arg),*),
            4 => $small::<4>($($arg),*),
            5 => $small::<5>($($arg),*),
            6 => $small::<6>($($arg),*),
            7 => $small::<7>($($arg),*),
            8 => $small::<8>($($arg),*),
            9 => $small::<9>($($arg),*),
            10 => $small::<10>($($arg),*),
            11 => $small::<11>($($arg),*),
            12 => $small::<12>($($arg),*),
            13 => $small::<13>($($arg),*),
            14 => $small::<14>($($arg),*),
            15 => $small::<15>($($arg),*),
            16 => $small::<16>($($arg),*),
            _ => $general,
        }
    };
}
pub(crate) use by_dim;

/// `by_fours!(i, start, end, { … })` is `for i in start..end { … }` with four iterations per loop trip (a quarter of the loop
/// overhead of the short row loops of the small kernels, whose bodies LLVM then unrolls), in
/// the same order, so every accumulation sees its terms in the same order.
macro_rules! by_fours {
    ($i:ident, $start:expr, $end:expr, $body:block) => {{
        let (start, end): (usize, usize) = ($start, $end);
        let len = end - start;
        for quad in 0..len / 4 {
            for $i in start + 4 * quad..start + 4 * quad + 4 $body
        }
        for $i in start + 4 * (len / 4)..end $body
    }};
}
pub(crate) use by_fours;

/// A row-major `D × D` buffer as an array of rows (the caller guarantees `x.len() == D·D`).
#[inline(always)]
pub(crate) fn rows_mut<const D: usize>(x: &mut [f64]) -> &mut [[f64; D]; D] {
    let (rows, _) = x.as_chunks_mut::<D>();
    rows.try_into().expect("a D x D buffer")
}

/// [`rows_mut`] for a shared buffer.
#[inline(always)]
pub(crate) fn rows<const D: usize>(x: &[f64]) -> &[[f64; D]; D] {
    let (rows, _) = x.as_chunks::<D>();
    rows.try_into().expect("a D x D buffer")
}

/// A length-`D` slice as an array (the caller guarantees the length).
#[inline(always)]
pub(crate) fn fixed<const D: usize>(x: &[f64]) -> &[f64; D] {
    x.try_into().expect("a length-D slice")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forcing_and_the_environment_choose_the_path() {
        force_path(Some(KernelPath::Portable));
        assert_eq!(default_path(), KernelPath::Portable);
        force_path(Some(KernelPath::Native));
        assert_eq!(default_path(), KernelPath::Native);
        force_path(None);
        // the accumulation: the former scalar loop's bits on both paths
        let (z, d) = ([0.5, 0.0, -1.25, 3.0], [0.1, -0.2, 0.3]);
        let mut reference = [0.7; 12];
        for i in 0..4 {
            if z[i] != 0.0 {
                for j in 0..3 {
                    reference[i * 3 + j] += z[i] * d[j];
                }
            }
        }
        let mut a = [0.7; 12];
        add_outer_product(&mut a, &z, &d);
        assert_eq!(a, reference);
        assert!(matches!(native_instruction_set(), "avx512" | "avx2" | "baseline" | "native"));
        assert_eq!(arch_name(arch(KernelPath::Portable)), "baseline");
    }

    /// The lane-sum finiteness check sees one non-finite entry anywhere (in a whole chunk of
    /// eight or in the tail), and the transpose is one, on both paths and at small and
    /// general sizes.
    #[test]
    fn finiteness_check_and_transpose() {
        // explicit paths, not `force_path`: the test above flips the process-wide switch
        let all_finite = all_finite_on;
        for path in [KernelPath::Portable, KernelPath::Native] {
            for n in [0usize, 1, 7, 8, 9, 16, 17, 256, 259] {
                let x: Vec<f64> = (0..n).map(|i| i as f64 * -1.5e300).collect();
                assert_eq!(all_finite(path, &x), n < 2 || (n - 1) as f64 * 1.5e300 < f64::MAX, "n {n}");
                let ok: Vec<f64> = (0..n).map(|i| (i as f64 - 3.0) * 1e200).collect();
                assert!(all_finite(path, &ok));
                for k in 0..n {
                    for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
                        let mut y = ok.clone();
                        y[k] = bad;
                        assert!(!all_finite(path, &y), "{path:?} n {n} k {k} {bad}");
                    }
                }
            }
            for d in [1usize, 3, 16, 17] {
                let m: Vec<f64> = (0..d * d).map(|i| i as f64).collect();
                let mut t = vec![0.0; d * d];
                transpose_on(path, &m, &mut t, d);
                for i in 0..d {
                    for j in 0..d {
                        assert_eq!(t[j * d + i], m[i * d + j]);
                    }
                }
            }
        }
    }
}
