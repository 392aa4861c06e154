//! Tests of the batch natural-gradient learner against independent routes and the LQR oracle.

use super::solve::{CgScratch, FisherBatch, cholesky_solve, conjugate_gradient};
use super::*;
use crate::learner::{Budget, Learner, run};
use nac_env::{Environment, Lqr, LqrParams, Step};
use nac_linalg::Matrix;
use nac_policy::batch::{BatchGaussian, FeatureMap};
use rand::{Rng, RngExt};
use rand_pcg::Pcg64;

fn lqr(gamma: f64) -> Lqr {
    // a 2-D system, one input
    let a = Matrix::from_rows(&[vec![1.0, 0.1], vec![0.0, 1.0]]).unwrap();
    let b = Matrix::from_rows(&[vec![0.0], vec![0.1]]).unwrap();
    let mut p = LqrParams::new(a, b, Matrix::from_diag(&[1.0, 0.1]), Matrix::from_diag(&[0.01]), gamma);
    p.s0 = Some(Matrix::from_diag(&[1.0, 1.0]));
    Lqr::new(p).unwrap()
}

fn params(e: usize, n: usize) -> BatchNgParams {
    BatchNgParams { num_envs: e, batch_steps: n, horizon: 100.0, ..BatchNgParams::default() }
}

/// A learner after a few iterations, and a clone of it just before the next update (whose
/// batch the linear-algebra tests read).
fn batch_of(kind: FeatureMap) -> (BatchNaturalGradient, BatchNaturalGradient) {
    let env = lqr(0.95);
    let mut rng = Pcg64::new(11, 3);
    let pi = policy_of(&kind, &mut rng);
    let mut l = BatchNaturalGradient::new(params(4, 800), pi, env.discount()).unwrap();
    // RunSummary is #[must_use] since issue 23 (silent): this helper only warms the learner up
    let _warm_up = run(&mut l, &env, &mut rng, Budget::updates(3));
    let before = l.clone();
    l.next_update(&env, &mut rng, usize::MAX).unwrap();
    (before, l)
}

fn feature_maps() -> Vec<FeatureMap> {
    let f = nac_policy::batch::FourierFeatures::new(2, 3, 1.0, &mut Pcg64::new(0, 0)).unwrap();
    let h = nac_policy::batch::MlpFeatures::new(2, [6, 4]).unwrap();
    vec![FeatureMap::Linear, FeatureMap::Fourier(f), FeatureMap::Mlp(h)]
}

/// A fresh 2-input, 1-action policy of the kind of `kind` (RFF: 40 features; MLP: its sizes).
fn policy_of(kind: &FeatureMap, rng: &mut Pcg64) -> BatchGaussian {
    match kind {
        FeatureMap::Linear => BatchGaussian::linear(2, 1, &[0.0]).unwrap(),
        FeatureMap::Fourier(_) => BatchGaussian::fourier(2, 1, 40, &[0.0], rng).unwrap(),
        FeatureMap::Mlp(h) => BatchGaussian::mlp(2, 1, h.hidden(), &[0.0], rng).unwrap(),
    }
}

/// The Fisher kinds whose matrix the rows' [`FisherBatch`] forms for a feature map (the
/// MLP's analytic one is the Gauss–Newton product instead, tested on its own).
fn fisher_kinds(kind: &FeatureMap) -> Vec<FisherKind> {
    if kind.has_params() {
        vec![FisherKind::Empirical]
    } else {
        vec![FisherKind::Empirical, FisherKind::Analytic]
    }
}

fn view<'a>(l: &'a BatchNaturalGradient, kind: FisherKind, inv_var: &'a [f64]) -> FisherBatch<'a> {
    let (rows, psi, phi, _) = l.last_batch();
    FisherBatch { kind, rows, psi, phi, f: l.policy().feature_dim(), inv_var }
}

/// `ĝ = ΨᵀÂ/N` of the last batch.
fn gradient(l: &BatchNaturalGradient) -> Vec<f64> {
    let (rows, psi, _, adv) = l.last_batch();
    let d = l.policy().num_params();
    let mut g = vec![0.0; d];
    for r in 0..rows {
        for k in 0..d {
            g[k] += psi[r * d + k] * adv[r] / rows as f64;
        }
    }
    g
}

#[test]
fn direct_and_conjugate_gradient_solves_agree_to_1e_8() {
    for kind in feature_maps() {
        let kinds = fisher_kinds(&kind);
        let (before, l) = batch_of(kind);
        let inv_var = [1.0 / before.policy().sigma(0).powi(2)];
        for fk in kinds {
            let fb = view(&l, fk, &inv_var);
            let d = fb.dim();
            let g = gradient(&l);
            let ridge = 1e-4 * fb.trace() / d as f64;
            let mut f = vec![0.0; d * d];
            fb.matrix(&mut f);
            let mut direct = g.clone();
            assert!(cholesky_solve(&mut f, d, ridge, &mut direct));
            let mut cg = g.clone();
            let rep = conjugate_gradient(
                |v, t, o| fb.apply(v, t, o),
                fb.rows,
                ridge,
                &g,
                &mut cg,
                10 * d,
                1e-14,
                &mut CgScratch::default(),
            );
            let norm = direct.iter().map(|v| v * v).sum::<f64>().sqrt();
            let err = direct.iter().zip(&cg).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
            assert!(
                err <= 1e-8 * norm,
                "{fk:?} d = {d}: ‖w_direct − w_cg‖ = {err:e}, ‖w‖ = {norm:e}, {rep:?}"
            );
            // the twin: stopped after 2 iterations CG is visibly off, so the check can fail
            let mut short = g.clone();
            conjugate_gradient(
                |v, t, o| fb.apply(v, t, o),
                fb.rows,
                ridge,
                &g,
                &mut short,
                2,
                0.0,
                &mut CgScratch::default(),
            );
            let err2 = direct.iter().zip(&short).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
            assert!(err2 > 1e-8 * norm, "{fk:?}: two CG iterations already agree ({err2:e})");
        }
    }
}

/// `Fv` of the batch's analytic Fisher by another route than the learner's
/// ([`GaussNewton`], matrix products over the batch): the per-observation
/// Gauss–Newton product [`BatchGaussian::fisher_vector_at`] row by row, averaged, for the
/// policy the batch was drawn with.
fn gauss_newton_apply(before: &BatchNaturalGradient, l: &BatchNaturalGradient, v: &[f64]) -> Vec<f64> {
    let (obs, _) = l.last_transitions();
    per_observation_products(before.policy(), obs, v)
}

fn per_observation_products(pi: &BatchGaussian, obs: &[f64], v: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; v.len()];
    let mut ws = pi.workspace();
    let rows = obs.chunks_exact(pi.obs_dim()).map(|o| pi.fisher_vector_at(o, v, &mut ws, &mut out)).count();
    out.iter_mut().for_each(|o| *o /= rows as f64);
    out
}

/// The analytic Fisher by two routes where both exist (the linear and RFF policies): the
/// rows' block-diagonal `ΦᵀΦ/(Nσ²) ⊕ 2I` and the per-observation Gauss–Newton product
/// `(1/N) Σ J(o)ᵀΣ⁻¹J(o) ⊕ 2I` agree to 1e-12 on the same batch.
#[test]
fn the_gauss_newton_product_is_the_block_diagonal_analytic_fisher_for_fixed_features() {
    let mut rng = Pcg64::new(4, 4);
    for kind in feature_maps().into_iter().filter(|k| !k.has_params()) {
        let (before, l) = batch_of(kind);
        let inv_var = [1.0 / before.policy().sigma(0).powi(2)];
        let fb = view(&l, FisherKind::Analytic, &inv_var);
        let v: Vec<f64> = (0..fb.dim()).map(|_| rng.random::<f64>() - 0.5).collect();
        let mut want = vec![0.0; v.len()];
        fb.apply(&v, &mut vec![0.0; fb.rows], &mut want);
        let got = gauss_newton_apply(&before, &l, &v);
        let scale = want.iter().map(|x| x.abs()).fold(0.0, f64::max);
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!((a - b).abs() <= 1e-12 * scale, "entry {k}: {a} vs {b}");
        }
    }
}

/// The MLP's analytic (Gauss–Newton) Fisher in the learner: its `w` with `solver = direct`
/// equals the one solved here from the dense matrix of the products (symmetric; the ridge
/// from the empirical trace, as the learner takes it); conjugate gradients on the products
/// give the same `w` to 1e-8 here and to 1e-6 in the learner (its residual tolerance); the
/// empirical Fisher gives another `w` on the same batch.
#[test]
fn the_mlps_analytic_fisher_solves_directly_and_by_conjugate_gradients_alike() {
    let kind = feature_maps().pop().unwrap();
    let (before, _) = batch_of(kind);
    let env = lqr(0.95);
    let step = |fisher, solver| {
        let mut x = before.clone();
        x.params.fisher = fisher;
        x.params.solver = solver;
        x.next_update(&env, &mut Pcg64::new(77, 1), usize::MAX).unwrap();
        x
    };
    let xd = step(FisherKind::Analytic, NgSolver::Direct);
    let d = before.policy().num_params();
    // ĝ and tr(ΨᵀΨ)/N from the row-by-row scores (the learner takes them from a backward
    // pass over the batch and does not form Ψ here)
    let (g, psi_trace) = row_score_moments(before.policy(), &xd);
    assert!(xd.last_batch().1.is_empty(), "the MLP's analytic Fisher forms no Ψ");
    let mut fmat = vec![0.0; d * d];
    let mut e = vec![0.0; d];
    for k in 0..d {
        e[k] = 1.0;
        let col = gauss_newton_apply(&before, &xd, &e);
        e[k] = 0.0;
        for r in 0..d {
            fmat[r * d + k] = col[r];
        }
    }
    for r in 0..d {
        for c in 0..r {
            let (a, b) = (fmat[r * d + c], fmat[c * d + r]);
            assert!((a - b).abs() <= 1e-12 * (a.abs() + b.abs()).max(1e-300), "F[{r},{c}] {a} vs {b}");
        }
    }
    let ridge = 1e-4 * psi_trace / d as f64;
    let mut direct = g.clone();
    assert!(cholesky_solve(&mut fmat, d, ridge, &mut direct));
    let dist = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    let norm = direct.iter().map(|v| v * v).sum::<f64>().sqrt();
    let learner_err = dist(&direct, xd.last_natural_gradient());
    // the learner forms F by matrix products over the batch, this test row by row: the two
    // agree to rounding (1e-12, nac_policy's gauss_newton tests), which the solve of the
    // barely-damped F (ridge 1e-4 · tr F/d) amplifies by its condition number to about 2e-10
    assert!(learner_err <= 1e-8 * norm, "the learner's direct w is {learner_err:e} off (‖w‖ = {norm:e})");
    let (rows, ..) = xd.last_batch();
    let (obs, _) = xd.last_transitions();
    let mut cg = g.clone();
    let apply = |v: &[f64], _: &mut [f64], o: &mut [f64]| {
        o.copy_from_slice(&per_observation_products(before.policy(), obs, v))
    };
    conjugate_gradient(apply, rows, ridge, &g, &mut cg, 10 * d, 1e-14, &mut CgScratch::default());
    let err = dist(&direct, &cg);
    assert!(err <= 1e-8 * norm, "‖w_direct − w_cg‖ = {err:e}, ‖w‖ = {norm:e}");
    let xc = step(FisherKind::Analytic, NgSolver::ConjugateGradient { iterations: 10 * d });
    let e2 = dist(xd.last_natural_gradient(), xc.last_natural_gradient());
    assert!(e2 <= 1e-6 * norm, "learner: direct vs cg {e2:e} of {norm:e}");
    let xe = step(FisherKind::Empirical, NgSolver::Direct);
    let e3 = dist(xd.last_natural_gradient(), xe.last_natural_gradient());
    assert!(e3 > 1e-3 * norm, "the analytic and empirical w agree ({e3:e})");
}

#[test]
fn the_fisher_vector_product_agrees_with_the_explicit_fisher() {
    for kind in feature_maps() {
        let kinds = fisher_kinds(&kind);
        let (before, l) = batch_of(kind);
        let pi = before.policy();
        let (rows, psi, phi, _) = l.last_batch();
        let (d, f) = (pi.num_params(), pi.feature_dim());
        let s2 = pi.sigma(0).powi(2);
        let inv_var = [1.0 / s2];
        // explicit F by a different route: the average of per-row matrices
        let mut emp = vec![0.0; d * d];
        let mut ana = vec![0.0; d * d];
        for r in 0..rows {
            let (p, x) = (&psi[r * d..(r + 1) * d], &phi[r * f..(r + 1) * f]);
            for a in 0..d {
                for b in 0..d {
                    emp[a * d + b] += p[a] * p[b] / rows as f64;
                }
            }
            // the point Fisher of the Gaussian head: φ̃φ̃ᵀ/σ² for W, 2 for log σ
            for a in 0..f {
                for b in 0..f {
                    ana[a * d + b] += x[a] * x[b] / s2 / rows as f64;
                }
            }
            ana[d * d - 1] += 2.0 / rows as f64;
        }
        let mut rng = Pcg64::new(5, 5);
        for (fk, explicit) in [(FisherKind::Empirical, &emp), (FisherKind::Analytic, &ana)] {
            if !kinds.contains(&fk) {
                continue;
            }
            let fb = view(&l, fk, &inv_var);
            let mut mat = vec![0.0; d * d];
            fb.matrix(&mut mat);
            for k in 0..d * d {
                assert!((mat[k] - explicit[k]).abs() <= 1e-10 * (1.0 + explicit[k].abs()), "{fk:?} F[{k}]");
            }
            for _ in 0..5 {
                let v: Vec<f64> = (0..d).map(|_| rng.random::<f64>() - 0.5).collect();
                let mut out = vec![0.0; d];
                fb.apply(&v, &mut vec![0.0; rows], &mut out);
                for a in 0..d {
                    let want: f64 = (0..d).map(|b| explicit[a * d + b] * v[b]).sum();
                    assert!(
                        (out[a] - want).abs() <= 1e-10 * (1.0 + want.abs()),
                        "{fk:?} (Fv)[{a}]: {} vs {want}",
                        out[a]
                    );
                }
            }
        }
        // the two Fishers differ on a finite batch but agree in expectation: same diagonal scale
        let s = pi.log_std_range().start;
        assert!((emp[s * d + s] - 2.0).abs() < 0.5, "E[ψ_σ²] = {} should be near 2", emp[s * d + s]);
    }
}

/// `ĝ = ΨᵀÂ/N` is the gradient of the importance-weighted surrogate
/// `L(θ) = mean(π_θ(a|s)/π_old(a|s) · Â)` at `θ_old`; central differences of `L` (through
/// `log π`, not the score) check it, and a score with a wrong sign fails the check.
#[test]
fn the_policy_gradient_is_the_surrogates_gradient_and_a_wrong_score_sign_is_caught() {
    for kind in feature_maps() {
        let (before, l) = batch_of(kind);
        let old = before.policy();
        let (rows, _, phi, adv) = l.last_batch();
        let (d, f, m) = (old.num_params(), old.feature_dim(), old.action_dim());
        let (obs, acts) = l.last_transitions();
        // the actions as drawn agree with the scores: ψ_W,bias = ε/σ² (the row's φ̃ of θ_old)
        for r in 0..rows {
            let mut mu = vec![0.0; m];
            old.mean_from_features(&phi[r * f..(r + 1) * f], &mut mu);
            let a = mu[0] + old.sigma(0).powi(2) * l.last_batch().1[r * d + f - 1];
            assert!((a - acts[r]).abs() < 1e-9 * (1.0 + a.abs()), "row {r}: {a} vs {}", acts[r]);
        }
        // log π from the observation, through the features' own forward pass at θ
        let log_pi = |p: &BatchGaussian, r: usize| {
            let mut x = vec![0.0; f];
            p.features(&obs[r * 2..(r + 1) * 2], &mut x);
            p.log_prob_from_features(&x, &acts[r..r + 1])
        };
        let surrogate = |theta: &[f64]| {
            let mut p = old.clone();
            p.set_params(theta).unwrap();
            (0..rows).map(|r| (log_pi(&p, r) - log_pi(old, r)).exp() * adv[r]).sum::<f64>() / rows as f64
        };
        let fd: Vec<f64> = (0..d)
            .map(|k| {
                let h = 1e-6;
                let mut t = old.params().to_vec();
                t[k] += h;
                let up = surrogate(&t);
                t[k] -= 2.0 * h;
                (up - surrogate(&t)) / (2.0 * h)
            })
            .collect();
        let g = gradient(&l);
        let off = |g: &[f64]| g.iter().zip(&fd).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let scale = fd.iter().map(|v| v.abs()).fold(0.0, f64::max);
        assert!(off(&g) <= 1e-6 * (1.0 + scale), "ĝ vs ∇L: {}", off(&g));
        let mut twin = g.clone();
        twin[0] = -twin[0];
        assert!(fd[0].abs() > 1e-4 && off(&twin) > 1e-3 * scale, "a wrong sign in the score passes");
    }
}

/// The learner on the 2-D LQR (a double integrator, unstable at K = 0) reaches the oracle's
/// optimum: the oracle's `J` of the learned gain (`W` through the normalizer) within 7.5% of
/// `J*` at the learned σ after 400 iterations, on 3 seeds, with no offset to speak of.
#[test]
fn it_learns_the_lqr_to_the_oracles_optimum() {
    let env = lqr(0.95);
    let opt = env.optimal().unwrap();
    let mut worst: f64 = 0.0;
    for seed in 0..3 {
        let pi = BatchGaussian::linear(2, 1, &[(0.5f64).ln()]).unwrap();
        // a KL step of ε = 0.01 keeps moving by that much near the optimum, where J is flat
        // in K: the final iterate sits within a few percent of J* (1.3–5.0% over seeds 0–5
        // when this was written), its gain within tens of percent of K*
        let p = BatchNgParams {
            step: crate::StepRule::KlBounded { epsilon: 0.01 },
            fisher: FisherKind::Analytic,
            ..params(8, 1600)
        };
        let mut l = BatchNaturalGradient::new(p, pi, env.discount()).unwrap();
        let s = run(&mut l, &env, &mut Pcg64::new(seed, 7), Budget::updates(400));
        assert_eq!(s.updates, 400, "{s:?}");
        let pi = l.policy();
        let z = pi.normalizer();
        let w = pi.weights();
        let k: Vec<f64> = (0..2).map(|j| w[j] * z.inv_std()[j]).collect();
        let offset = w[2] - (0..2).map(|j| k[j] * z.mean()[j]).sum::<f64>();
        let kmat = Matrix::from_row_major(1, 2, k.clone()).unwrap();
        let sigma = [pi.sigma(0)];
        let j = env.expected_return(&kmat, &sigma).unwrap();
        let j_star = env.expected_return(&opt.k, &sigma).unwrap();
        let gap = (j - j_star) / j_star.abs();
        let kerr = (0..2).map(|i| (k[i] - opt.k.get(0, i)).abs() / opt.k.get(0, i).abs()).fold(0.0, f64::max);
        eprintln!(
            "seed {seed}: K = {k:?} vs K* = {:?}, offset {offset:.2e}, σ = {:.3e}, J gap {gap:.2e}, K err {kerr:.3}",
            opt.k.row(0),
            sigma[0]
        );
        assert!(gap.abs() < 0.075 && offset.abs() < 0.2, "seed {seed}");
        worst = worst.max(gap.abs());
    }
    // the untrained policy (K = 0) is far from it: the check can fail
    let zero = Matrix::from_row_major(1, 2, vec![0.0, 0.0]).unwrap();
    let j0 = env.expected_return(&zero, &[0.5]);
    assert!(j0.is_err() || (j0.unwrap() - opt.j).abs() / opt.j.abs() > 0.1);
    eprintln!("worst J gap {worst:.2e}");
}

/// An environment whose observation turns NaN at one step and whose second component never
/// varies.
#[derive(Debug, Clone)]
struct Faulty {
    nan_at: Option<f64>,
}

impl Environment for Faulty {
    fn state_dim(&self) -> usize {
        3
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn discount(&self) -> f64 {
        0.99
    }
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        x.copy_from_slice(&[rng.random::<f64>() - 0.5, 0.0, 7.0]);
    }
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], _rng: &mut R, next: &mut [f64]) -> Step {
        next[0] = 0.9 * x[0] + 0.1 * u[0];
        next[1] = x[1] + 1.0;
        next[2] = 7.0;
        if self.nan_at == Some(next[1]) {
            next[0] = f64::NAN;
        }
        Step { reward: -x[0] * x[0], terminated: false, truncated: next[1] >= 50.0 }
    }
}

#[test]
fn constant_components_are_harmless_and_a_nan_observation_names_iteration_and_step() {
    let env = Faulty { nan_at: None };
    let pi = BatchGaussian::linear(3, 1, &[0.0]).unwrap();
    let mut l = BatchNaturalGradient::new(params(2, 200), pi, 0.99).unwrap();
    let s = run(&mut l, &env, &mut Pcg64::new(1, 1), Budget::updates(5));
    assert_eq!(s.updates, 5, "{s:?}");
    assert!(l.policy().params().iter().all(|v| v.is_finite()));
    // a NaN at the 30th step of an episode, in iteration 0
    let env = Faulty { nan_at: Some(30.0) };
    let mut l = BatchNaturalGradient::new(params(2, 200), BatchGaussian::linear(3, 1, &[0.0]).unwrap(), 0.99)
        .unwrap();
    let theta0 = l.policy().params().to_vec();
    let err = l.next_update(&env, &mut Pcg64::new(1, 1), usize::MAX).unwrap_err();
    match err {
        crate::AlgoError::NonFiniteInput { what: "observation", iteration: 0, step, env: 0, index: 0 } => {
            assert_eq!(step, 2 * 29, "{err}")
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(l.policy().params(), &theta0[..]);
}

#[test]
fn the_same_seed_gives_the_same_bits_and_a_checkpoint_resumes_them() {
    let env = lqr(0.95);
    let go = |l: &mut BatchNaturalGradient, from: u64, to: u64| {
        for it in from..to {
            let mut rng = iteration_rng(42, it);
            l.next_update(&env, &mut rng, usize::MAX).unwrap();
        }
    };
    let critic = MlpBaselineParams { hidden: [8, 6], epochs: 2, minibatch: 64, learning_rate: 1e-3 };
    let kinds = feature_maps()
        .into_iter()
        .map(|k| (k, 0, None))
        .chain([(FeatureMap::Linear, 16, None), (FeatureMap::Linear, 0, Some(critic))]);
    for (kind, k, mlp) in kinds {
        // k > 0: a baseline with Fourier features, whose projection the checkpoint rebuilds;
        // an MLP critic, whose weights, Adam moments and target scale it carries
        let p = BatchNgParams { baseline_features: k, baseline_seed: 7, baseline_mlp: mlp, ..params(3, 300) };
        let pi = policy_of(&kind, &mut Pcg64::new(2, 2));
        let mut a = BatchNaturalGradient::new(p, pi.clone(), 0.95).unwrap();
        assert_eq!(a.baseline().fourier_features(), k);
        assert_eq!(matches!(a.baseline(), Baseline::Mlp(_)), mlp.is_some());
        go(&mut a, 0, 6);
        let mut b = BatchNaturalGradient::new(p, pi, 0.95).unwrap();
        go(&mut b, 0, 3);
        let bytes = b.to_checkpoint(b"history");
        let (mut c, extra) = BatchNaturalGradient::from_checkpoint(&bytes).unwrap();
        assert_eq!(extra, b"history");
        go(&mut c, 3, 6);
        let bits =
            |l: &BatchNaturalGradient| l.policy().params().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&c));
        assert_eq!(a.policy(), c.policy());
        assert_eq!(a.baseline().weights(), c.baseline().weights());
        // without the checkpoint's normalizer, the resumed run differs (the check can fail)
        go(&mut b, 3, 6);
        assert_eq!(bits(&a), bits(&b));
        let mut d = c.clone();
        d.policy.normalizer_mut().merge_batch(&[1.0, 1.0]);
        go(&mut d, 6, 7);
        go(&mut c, 6, 7);
        assert_ne!(bits(&c), bits(&d));
    }
    // Fourier features belong to the linear baseline: with the MLP critic they are refused
    let p = BatchNgParams { baseline_features: 16, baseline_mlp: Some(critic), ..params(3, 300) };
    let e = BatchNaturalGradient::new(p, BatchGaussian::linear(2, 1, &[0.0]).unwrap(), 0.95).unwrap_err();
    assert!(matches!(e, crate::AlgoError::InvalidHyperparameter { name: "baseline_features", .. }), "{e}");
}

#[test]
fn next_step_reset_transitions_are_dropped_and_truncations_bootstrap() {
    // push interface: 2 copies, 3 vector steps; copy 1's second step is a NEXT_STEP reset
    let pi = BatchGaussian::linear(1, 1, &[0.0]).unwrap();
    let mut l = BatchNaturalGradient::new(params(2, 6), pi, 0.9).unwrap();
    let mut rng = Pcg64::new(0, 0);
    let mut a = [0.0; 2];
    l.begin_batch();
    l.act(&[0.0, 1.0], &mut rng, &mut a).unwrap();
    l.observe(&[1.0, 1.0], &[false, true], &[false, false], &[0.5, 9.0], None).unwrap();
    l.act(&[0.5, 9.0], &mut rng, &mut a).unwrap();
    l.observe(&[1.0, 0.0], &[false, false], &[false, false], &[0.7, 2.0], Some(&[true, false])).unwrap();
    l.act(&[0.7, 2.0], &mut rng, &mut a).unwrap();
    l.observe(&[1.0, 1.0], &[false, false], &[true, false], &[0.8, 3.0], None).unwrap();
    let u = l.update().unwrap();
    assert_eq!((u.batch_steps, u.episodes), (5, 2));
    assert!((u.mean_return - 2.0).abs() < 1e-12, "{u:?}");
    // a wrong length is a typed error, not a panic
    l.begin_batch();
    assert!(l.act(&[0.0], &mut rng, &mut a).is_err());
    assert!(l.act(&[f64::INFINITY, 0.0], &mut rng, &mut a).is_err());
}

/// A contextual bandit with a nonlinear best action: `x ~ U(−1, 1)`, reward
/// `−(u − sin 3x)²`, every episode one step. The best linear policy leaves the residual
/// variance of `sin 3x` about its linear fit, ≈ 0.165, in the reward; an MLP need not.
#[derive(Debug, Clone)]
struct SineBandit;

impl Environment for SineBandit {
    fn state_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn discount(&self) -> f64 {
        0.9
    }
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, x: &mut [f64]) {
        x[0] = 2.0 * rng.random::<f64>() - 1.0;
    }
    fn step<R: Rng + ?Sized>(&self, x: &[f64], u: &[f64], _rng: &mut R, next: &mut [f64]) -> Step {
        next[0] = x[0];
        Step { reward: -(u[0] - (3.0 * x[0]).sin()).powi(2), terminated: true, truncated: false }
    }
}

/// The MLP policy on the learner: with either Fisher (conjugate gradients, `d` past the
/// direct limit) and backtracking, the learner fits the sine bandit's nonlinear best action,
/// beyond what the linear policy reaches with the same settings (the check the MLP's extra
/// capacity must pass); its hidden layers move and its θ stays finite.
#[test]
fn the_mlp_policy_beats_the_linear_one_on_a_nonlinear_bandit_with_either_fisher() {
    let env = SineBandit;
    let mut rng = Pcg64::new(3, 1);
    let mlp = BatchGaussian::mlp(1, 1, [16, 16], &[(0.5f64).ln()], &mut rng).unwrap();
    assert!(mlp.num_params() > 256, "d = {} should take the CG route", mlp.num_params());
    for fisher in [FisherKind::Empirical, FisherKind::Analytic] {
        let p = BatchNgParams { backtracking: Some(Backtracking::default()), fisher, ..params(4, 1000) };
        let train = |pi: &BatchGaussian| {
            let mut l = BatchNaturalGradient::new(p, pi.clone(), 0.9).unwrap();
            for it in 0..60 {
                let u = l.next_update(&env, &mut iteration_rng(9, it), usize::MAX).unwrap().update.unwrap();
                assert!(u.kl < 0.1, "{u:?}");
            }
            // the deterministic policy's mean squared error on a grid
            let mut s = vec![0.0; l.policy().feature_dim()];
            let mse = (0..200)
                .map(|k| {
                    let x = -1.0 + (k as f64 + 0.5) / 100.0;
                    let mut a = [0.0];
                    l.policy().act(&[x], &mut s, &mut a);
                    (a[0] - (3.0 * x).sin()).powi(2)
                })
                .sum::<f64>()
                / 200.0;
            (l, mse)
        };
        let (l, mse_mlp) = train(&mlp);
        let (_, mse_lin) = train(&BatchGaussian::linear(1, 1, &[(0.5f64).ln()]).unwrap());
        eprintln!(
            "sine bandit ({fisher:?} Fisher), mean squared error of μ: MLP {mse_mlp:.4}, linear {mse_lin:.4}"
        );
        assert!(mse_lin > 0.12, "{fisher:?}: the linear policy fits sin 3x ({mse_lin})");
        assert!(mse_mlp < 0.5 * mse_lin, "{fisher:?}: MLP {mse_mlp} vs linear {mse_lin}");
        let moved = l.policy().body().iter().zip(mlp.body()).filter(|(a, b)| a != b).count();
        assert!(moved > mlp.body().len() / 2, "{fisher:?}: the hidden layers did not move ({moved})");
        assert!(l.policy().params().iter().all(|v| v.is_finite()));
    }
}

/// A failed baseline fit is reported, not kept silent: an MLP critic whose Adam steps are
/// 1e300 (a valid, absurd learning rate) blows its weights up to non-finite values, the fit
/// is refused with the critic's state unchanged, and the update says so
/// (`baseline_fitted = false`); the same run with the default rate reports every fit. A
/// concurrent fit reports the same once joined (the update itself cannot know it yet).
#[test]
fn a_failed_baseline_fit_is_reported_in_the_update() {
    use super::mlp_baseline::MlpBaselineParams;
    let env = lqr(0.95);
    let fits = |learning_rate: f64, concurrent: bool| {
        let mlp = MlpBaselineParams { hidden: [8, 8], epochs: 2, minibatch: 64, learning_rate };
        let p = BatchNgParams { baseline_mlp: Some(mlp), ..params(2, 400) };
        let pi = BatchGaussian::linear(2, 1, &[0.0]).unwrap();
        let mut l = BatchNaturalGradient::new(p, pi, env.discount()).unwrap();
        l.set_concurrent_baseline(concurrent);
        let mut rng = Pcg64::new(5, 5);
        (0..3)
            .map(|_| {
                let before = l.baseline().weights();
                let u = l.next_update(&env, &mut rng, usize::MAX).unwrap().update.unwrap();
                let kept = l.baseline().weights() == before;
                let fit = l.baseline_fit(true).expect("a fit was made");
                assert_eq!(fit.iteration, u.iteration);
                assert_eq!(u.baseline_fitted, if concurrent { None } else { Some(fit.fitted) });
                assert!(fit.fitted != kept, "fitted {} but weights kept {kept}", fit.fitted);
                fit.fitted
            })
            .collect::<Vec<_>>()
    };
    for concurrent in [false, true] {
        assert_eq!(fits(1e-3, concurrent), [true, true, true]);
        assert_eq!(fits(1e300, concurrent), [false, false, false]);
    }
}

/// The baseline's fit on a thread of its own, beside the next batch's collection, gives the
/// bits of the fit in place: the policy, the baseline and the checkpoint after six
/// iterations, on the linear baseline and the MLP critic. The check can fail: a baseline one
/// fit behind (what reading it before the concurrent fit is joined would give) changes the
/// policy. Each update joins the previous fit, and no sooner: right after update `k` the
/// latest joined fit is `k − 1`'s, and waiting gives `k`'s.
#[test]
fn the_concurrent_baseline_fit_gives_the_bits_of_the_fit_in_place() {
    let env = lqr(0.95);
    let critic = MlpBaselineParams { hidden: [8, 6], epochs: 3, minibatch: 64, learning_rate: 1e-3 };
    for mlp in [None, Some(critic)] {
        let p = BatchNgParams { baseline_mlp: mlp, ..params(3, 300) };
        let pi = policy_of(&FeatureMap::Linear, &mut Pcg64::new(2, 2));
        let run = |concurrent: bool, lag: bool| {
            let mut l = BatchNaturalGradient::new(p, pi.clone(), 0.95).unwrap();
            l.set_concurrent_baseline(concurrent);
            for it in 0..6 {
                let before = l.baseline().weights();
                let u = l.next_update(&env, &mut iteration_rng(42, it), usize::MAX).unwrap().update.unwrap();
                if concurrent {
                    assert_eq!(
                        l.baseline_fit(false).map(|f| f.iteration),
                        (it > 0).then_some(u.iteration - 1)
                    );
                    assert_eq!(l.baseline_fit(true).map(|f| f.iteration), Some(u.iteration));
                }
                if lag {
                    // the fault: the next update reads the baseline as it was before this fit
                    let after = l.baseline().weights();
                    assert_ne!(after, before, "the fit changed nothing, so the fault would not show");
                    assert!(l.baseline.get_mut().set_weights(&before));
                }
            }
            let bits = l.policy().params().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            (bits, l.baseline().weights(), l.to_checkpoint(b""))
        };
        let (here, beside) = (run(false, false), run(true, false));
        assert_eq!(here.0, beside.0, "policy, {mlp:?}");
        assert_eq!(here.1, beside.1, "baseline, {mlp:?}");
        assert_eq!(here.2, beside.2, "checkpoint, {mlp:?}");
        assert_ne!(run(false, true).0, here.0, "a lagging baseline left the policy unchanged, {mlp:?}");
    }
}

/// The three feature maps' policies (`n` inputs, 2 actions; 9 Fourier features, MLP layers
/// of 7 and 5), each with its normalizer merged from the first 10 rows of `obs` and a
/// random θ (`log σ` kept): the fixtures of the tests that hold a batch route against a
/// row-by-row one (forward.rs, gauss_newton.rs).
pub(super) fn random_policies(n: usize, obs: &[f64], rng: &mut Pcg64) -> Vec<BatchGaussian> {
    let lin = BatchGaussian::linear(n, 2, &[-0.3, 0.2]).unwrap();
    let rff = BatchGaussian::fourier(n, 2, 9, &[0.1, -0.5], rng).unwrap();
    let mlp = BatchGaussian::mlp(n, 2, [7, 5], &[0.1, -0.5], rng).unwrap();
    let mut out = vec![];
    for mut pi in [lin, rff, mlp] {
        pi.normalizer_mut().merge_batch(&obs[..10 * n]);
        let log_std = pi.log_std_range();
        let theta: Vec<f64> = (0..pi.num_params())
            .map(|k| if log_std.contains(&k) { pi.params()[k] } else { rng.random::<f64>() - 0.5 })
            .collect();
        pi.set_params(&theta).unwrap();
        out.push(pi);
    }
    out
}

/// The MLP learner of [`batch_of`] just before an update, and one update of a clone of it
/// with its parameters changed by `set` (a fixed generator for the update's batch): the
/// learner after the update and its report.
fn mlp_update(
    set: impl FnOnce(&mut BatchNgParams),
) -> (BatchNaturalGradient, BatchNaturalGradient, BatchNgUpdate) {
    let (before, _) = batch_of(feature_maps().pop().unwrap());
    let mut x = before.clone();
    set(&mut x.params);
    let u = x.next_update(&lqr(0.95), &mut Pcg64::new(77, 1), usize::MAX).unwrap().update.unwrap();
    (before, x, u)
}

/// The Euclidean distance of two vectors.
fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt()
}

/// `fisher_subsample = k`: the learner's natural gradient is the solve with the Fisher of
/// every k-th row (by the per-observation route) and the ridge from every row's scores;
/// with every row's Fisher it would be another `w`; `k > 1` is refused where it cuts
/// nothing (fixed features, the empirical Fisher) and `k = 0` always.
#[test]
fn a_subsampled_fisher_reads_every_kth_row() {
    let (before, x, _) = mlp_update(|p| {
        (p.fisher, p.solver, p.fisher_subsample) = (FisherKind::Analytic, NgSolver::Direct, 3)
    });
    let d = before.policy().num_params();
    let (obs, _) = x.last_transitions();
    let (pi, n) = (before.policy(), before.policy().obs_dim());
    let (g, tr) = row_score_moments(pi, &x);
    let solve = |sub: &[f64]| gauss_newton_solve(pi, sub, &g, 1e-4 * tr / d as f64);
    let every_third: Vec<f64> = obs.chunks_exact(n).step_by(3).flatten().copied().collect();
    let want = solve(&every_third);
    let norm = dist(&want, &vec![0.0; d]);
    let err = dist(&want, x.last_natural_gradient());
    assert!(err <= 1e-8 * norm, "w with every third row's Fisher is {err:e} off (‖w‖ = {norm:e})");
    let full = solve(obs);
    assert!(dist(&full, x.last_natural_gradient()) > 1e-3 * norm, "every row's Fisher gives the same w");
    let p = |fisher, k| BatchNgParams { fisher, fisher_subsample: k, ..params(4, 800) };
    let lin = BatchGaussian::linear(2, 1, &[0.0]).unwrap();
    let mlp = before.policy().clone();
    for (pp, pi) in [
        (p(FisherKind::Analytic, 2), lin.clone()),
        (p(FisherKind::Empirical, 2), mlp.clone()),
        (p(FisherKind::Analytic, 0), mlp),
    ] {
        let e = BatchNaturalGradient::new(pp, pi, 0.95).unwrap_err();
        assert!(matches!(e, crate::AlgoError::InvalidHyperparameter { name: "fisher_subsample", .. }), "{e}");
    }
    BatchNaturalGradient::new(p(FisherKind::Analytic, 1), lin, 0.95).unwrap();
}

/// `w = (F + λI)⁻¹ g` with `F` the Gauss–Newton Fisher of the observations `obs` formed
/// column by column from the per-observation products, solved by Cholesky.
fn gauss_newton_solve(pi: &BatchGaussian, obs: &[f64], g: &[f64], lam: f64) -> Vec<f64> {
    let d = pi.num_params();
    let mut fmat = vec![0.0; d * d];
    let mut e = vec![0.0; d];
    for k in 0..d {
        e[k] = 1.0;
        let col = per_observation_products(pi, obs, &e);
        e[k] = 0.0;
        for r in 0..d {
            fmat[r * d + k] = col[r];
        }
    }
    let mut w = g.to_vec();
    assert!(cholesky_solve(&mut fmat, d, lam, &mut w));
    w
}

/// `damping = δ` adds `δ` to the relative ridge: the learner's `w` is the solve with
/// `λ = ridge · tr F/d + δ` (the trace from the row-by-row scores, the Fisher from the
/// per-observation products), it reports that `λ`, and without the `δ` the solve gives another
/// `w`; a negative or non-finite `δ` is refused.
#[test]
fn an_absolute_damping_adds_to_the_relative_ridge() {
    let (before, x, u) =
        mlp_update(|p| (p.fisher, p.solver, p.damping) = (FisherKind::Analytic, NgSolver::Direct, 0.3));
    let (pi, d) = (before.policy(), before.policy().num_params());
    let (obs, _) = x.last_transitions();
    let (g, tr) = row_score_moments(pi, &x);
    let lam = 1e-4 * tr / d as f64 + 0.3;
    assert!((u.damping - lam).abs() <= 1e-12 * lam, "reported λ {} against {lam}", u.damping);
    let want = gauss_newton_solve(pi, obs, &g, lam);
    let norm = dist(&want, &vec![0.0; d]);
    let err = dist(&want, x.last_natural_gradient());
    assert!(err <= 1e-8 * norm, "w with λ = ridge·tr/d + δ is {err:e} off (‖w‖ = {norm:e})");
    let undamped = gauss_newton_solve(pi, obs, &g, lam - 0.3);
    assert!(dist(&undamped, x.last_natural_gradient()) > 1e-3 * norm, "δ changed nothing");
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        let p = BatchNgParams { damping: bad, ..params(4, 800) };
        let e = BatchNaturalGradient::new(p, before.policy().clone(), 0.95).unwrap_err();
        assert!(matches!(e, crate::AlgoError::InvalidHyperparameter { name: "damping", .. }), "{e}");
    }
}

/// `damped_step`: the same `w`, a step of length `√(2ε / wᵀ(F̂ + λI)w) ‖w‖` — checked
/// against `wᵀF̂w` recovered from the undamped run's step (`α = ‖Δ‖/‖w‖`, `wᵀF̂w = 2ε/α²`),
/// `λ` as reported and `‖w‖` — and a predicted KL below `ε` (the undamped one's is `ε`).
#[test]
fn a_damped_step_reads_the_damped_quadratic_form() {
    let run = |damped: bool| {
        let (before, x, u) =
            mlp_update(|p| (p.fisher, p.damping, p.damped_step) = (FisherKind::Analytic, 0.3, damped));
        (before, u, x.last_natural_gradient().to_vec())
    };
    let ((before, plain, w), (_, damped, w2)) = (run(false), run(true));
    assert_eq!(w, w2, "the solve does not depend on the step's form");
    let eps = match before.params.step {
        crate::StepRule::KlBounded { epsilon } => epsilon,
        crate::StepRule::Fixed { .. } => unreachable!("the tests' learners are KL-bounded"),
    };
    let w_norm2: f64 = w.iter().map(|v| v * v).sum();
    let alpha_plain = plain.step_norm / w_norm2.sqrt();
    let w_f_w = 2.0 * eps / (alpha_plain * alpha_plain);
    let want = (2.0 * eps / (w_f_w + damped.damping * w_norm2)).sqrt() * w_norm2.sqrt();
    assert!((damped.step_norm - want).abs() <= 1e-9 * want, "step {} against {want}", damped.step_norm);
    assert!((plain.predicted_kl - eps).abs() <= 1e-12 * eps);
    assert!(damped.predicted_kl < 0.99 * eps, "predicted KL {} against ε {eps}", damped.predicted_kl);
}

/// `ĝ = ΨᵀÂ/N` and `tr(ΨᵀΨ)/N` of `l`'s last batch from the row-by-row scores of `pi` (the
/// policy the batch was drawn with; one action per row): the route the learner does not
/// take for the MLP's analytic Fisher, which forms no `Ψ`.
fn row_score_moments(pi: &BatchGaussian, l: &BatchNaturalGradient) -> (Vec<f64>, f64) {
    let ((obs, act), (rows, _, _, adv)) = (l.last_transitions(), l.last_batch());
    let (d, n) = (pi.num_params(), pi.obs_dim());
    let (mut g, mut tr, mut psi, mut ws) = (vec![0.0; d], 0.0, vec![0.0; d], pi.workspace());
    for r in 0..rows {
        pi.score(&obs[r * n..(r + 1) * n], &act[r..r + 1], &mut ws, &mut psi);
        for (gk, p) in g.iter_mut().zip(&psi) {
            *gk += adv[r] * p / rows as f64;
        }
        tr += psi.iter().map(|p| p * p).sum::<f64>() / rows as f64;
    }
    (g, tr)
}
