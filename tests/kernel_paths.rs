//! The same bits on every kernel path: NAC runs and the LSTD-Q critic, run once with the
//! kernels forced onto the portable path (the crate's baseline target, SSE2 on x86-64) and
//! once on the native path `pulp` picks for this CPU (AVX2 or AVX-512), must agree to the
//! last bit (`nac_linalg::simd`).
//!
//! The test states which instruction sets it compared, and fails when the CPU has a wider
//! set than the baseline but the native run did not use it (two runs on one path compare
//! nothing). On a CPU with only the baseline set both runs share one path; the test says so.
//!
//! One test function, so the process-wide [`force_path`] switch is never flipped by a
//! concurrent test.

use nac::algo::convergence::ConvergenceTest;
use nac::algo::lstd_q::{CriticSolver, LstdQ, LstdQConfig, Next};
use nac::algo::nac::{Nac, NacParams, StepEvent};
use nac::env::CartPoleLinear;
use nac::linalg::simd::{KernelPath, force_path, instruction_set, native_instruction_set};
use nac::linalg::{RecursiveInverse, lu_solve_in_place};
use nac::policy::{LinearGaussian, Policy, QuadraticBasis, SigmaParam};
use rand::RngExt;
use rand_pcg::Pcg64;

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// Everything a NAC run on the cart-pole (d = 16) leaves behind: the policy parameters after
/// every actor update, and the update count.
fn nac_run(solver: CriticSolver, noise_sd: f64, steps: usize) -> (Vec<Vec<u64>>, usize) {
    let env = CartPoleLinear::peters2003().with_noise_sd(noise_sd).unwrap();
    let k_star = env.lqr().optimal().unwrap().k;
    let k0: Vec<f64> = k_star.as_slice().iter().zip([1.3, 0.8, 1.2, 0.7]).map(|(k, f)| k * f).collect();
    let policy = LinearGaussian::new(4, 1, &k0, &[0.7], SigmaParam::nc2008()).unwrap();
    let convergence = ConvergenceTest::nc2008(if noise_sd > 0.0 { 2000 } else { 200 });
    let params = NacParams { beta: 0.0, lambda: 0.0, solver, convergence, ..NacParams::fixed(30.0) };
    let mut nac = Nac::new(params, &env, policy, QuadraticBasis::new(4, 0.1).unwrap()).unwrap();
    let mut rng = Pcg64::new(42, 1);
    let mut trace = Vec::new();
    for _ in 0..steps {
        if let StepEvent::Update(_) = nac.step(&env, &mut rng).unwrap() {
            trace.push(bits(nac.policy().params()));
        }
    }
    let updates = trace.len();
    (trace, updates)
}

/// The LSTD-Q(λ) critic alone on random transitions: its solution after every 50 samples.
fn critic_run(solver: CriticSolver, d: usize) -> Vec<Vec<u64>> {
    let (nv, nw) = (d / 2, d - d / 2);
    let config = LstdQConfig { gamma: 0.95, lambda: 0.7, solver };
    let mut critic = LstdQ::new(nv, nw, config).unwrap();
    let mut rng = Pcg64::new(7, 3);
    let mut draw = |n: usize| -> Vec<f64> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let mut out = Vec::new();
    for t in 0..1000 {
        let (phi, psi, next, r) = (draw(nv), draw(nw), draw(nv), draw(1)[0]);
        let end = if t % 97 == 96 { Next::Truncated(&next) } else { Next::Continue(&next) };
        critic.observe(&phi, &psi, r, end).unwrap();
        if t % 50 == 49 && critic.solve().is_ok() {
            out.push(bits(critic.solution()));
        }
    }
    out
}

#[test]
fn every_kernel_path_gives_the_same_bits() {
    let native = native_instruction_set();
    let ran = (instruction_set(KernelPath::Portable), instruction_set(KernelPath::Native));
    eprintln!(
        "this CPU's best instruction set: {native}; compared: portable = {}, native = {}",
        ran.0, ran.1
    );
    assert_eq!(ran.0, "baseline", "the portable path must run the baseline set");
    assert_eq!(ran.1, native, "the native path runs {} although the CPU has {native}", ran.1);
    if native == "baseline" {
        eprintln!(
            "only the baseline set runs on this CPU: both runs share one path, no cross-path comparison"
        );
    }
    let mut runs: Vec<Vec<(String, Vec<Vec<u64>>)>> = Vec::new();
    for path in [KernelPath::Portable, KernelPath::Native] {
        force_path(Some(path));
        assert_eq!(
            RecursiveInverse::new(3, 1.0).unwrap().path(),
            path,
            "the switch did not reach new objects"
        );
        let mut out = Vec::new();
        for (what, solver) in [
            ("recursive", CriticSolver::Recursive { delta: 1e-12 }),
            ("exact, ridge 1e-9", CriticSolver::Exact { ridge: 1e-9 }),
            ("exact, no ridge", CriticSolver::Exact { ridge: 0.0 }),
        ] {
            for noise in [0.0, 0.001] {
                let (trace, updates) = nac_run(solver, noise, 30_000);
                assert!(updates >= 5, "{what}, noise {noise}: only {updates} updates: vacuous");
                out.push((format!("NAC {what}, noise {noise}"), trace));
            }
            for d in [16, 23] {
                let trace = critic_run(solver, d);
                assert!(trace.len() >= 10, "{what}, d {d}: {} solves", trace.len());
                out.push((format!("critic {what}, d {d}"), trace));
            }
        }
        // the free LU solve
        let mut rng = Pcg64::new(11, 0);
        let a: Vec<f64> = (0..400).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (mut m, mut x) = (a.clone(), (0..20).map(|i| i as f64).collect::<Vec<f64>>());
        lu_solve_in_place(&mut m, &mut x, 20).unwrap();
        out.push(("lu_solve_in_place".into(), vec![bits(&m), bits(&x)]));
        runs.push(out);
    }
    force_path(None);
    let (portable, native) = (&runs[0], &runs[1]);
    for ((what, p), (_, n)) in portable.iter().zip(native) {
        assert_eq!(p.len(), n.len(), "{what}: a different number of updates");
        for (k, (a, b)) in p.iter().zip(n).enumerate() {
            assert_eq!(a, b, "{what}: entry {k} differs between the portable and the native path");
        }
        eprintln!("{what}: {} snapshots identical", p.len());
    }
}
