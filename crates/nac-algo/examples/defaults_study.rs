//! Measures how `NacParams` candidates do on the systems of `tests/defaults.rs`: random stable
//! LQRs (2–4 states, 1–2 inputs, from `K = 0`, `σ = 1`) and the shipped cart-pole config, each
//! trained for 50 000 steps with only environment, policy and basis given; reports the gap
//! `(J* − J(K, 0)) / |J*|` per system, its median and maximum, and how many reach ≤ 1%.
//!
//! ```text
//! cargo run -p nac-algo --release --example defaults_study -- [options]
//!   --epsilon E        KL step ε (default: NacParams::default())
//!   --alpha A          fixed step α instead of the KL step
//!   --min-samples N    convergence test armed after N samples
//!   --delta D          recursive critic δ
//!   --window H,DEG,N   window test ∠(w_t, w_{t−τ}) ≤ DEG° for τ ≤ H, armed after N samples
//!   --beta B           critic forgetting β
//!   --per-unknown C    convergence test armed after C·d samples, d = dim φ + dim θ of the
//!                      case (overrides --min-samples / the window's N)
//!   --exact            exact critic (ridge 0) instead of the recursive one
//!   --rebuild N        rebuild_every
//!   --sigma P          nc2008 | log | direct   (default nc2008)
//!   --scale S          QuadraticBasis scale on the random systems (default: the
//!                      environment's, `default_quadratic_basis`: 1, the RMS start state)
//!   --cp-scale S       basis scale on the cart-pole (default: the environment's, 0.1)
//!   --no-residuals     ablation: no advantage residual features (advantage_residuals = false)
//!   --reversed         the wrong-direction twin: train on negated rewards
//!   --random N         number of random systems (default 24)
//!   --cartpoles N      number of cart-pole starts (default 4)
//!   --seed S           system seed (default 11)
//!   --run-seed S       sampling seed (default 1)
//!   --steps N          step budget (default 50 000)
//!   --quiet            summary only
//!   --only I           run only case I (with DEFAULTS_TRACE=1 in the environment, every
//!                      update is printed)
//! ```

//!
//! Each line reports the final gap and the best gap the run passed through (they differ when
//! a run reached the goal and then left it), the termination (an unstable final gain ends
//! `diverged`, whatever the budget) and `FAIL` for a final gap above 1%.
//!
//! Findings (`--random 48 --cartpoles 8`, 50 000 steps, pass = final gap ≤ 1%; the table of
//! seeds 11–14 is in `docs/guide.md`, "What to expect on other systems"): with the defaults
//! (advantage residual features, the environment's basis scale) every seed passes 56 of 56.
//! `--no-residuals` brings back the misses, all on two-input systems with coupled inputs:
//! the cross term of the advantage enters `w` as noise and a constant-KL step walks the gain
//! around `K*` (more samples do not help: the KL step divides the noise out again).
//! `--cp-scale 1` (raw monomials on the cart-pole; `--random 1 --cartpoles 8`, seed 11): 6 of
//! the 8 starts reach 1% of `J*` (best gap 2·10⁻³–9·10⁻³) and then leave it, 2 never do (best
//! 2.8·10⁻² and 4.3·10⁻²), and all 8 end on an unstable gain (`diverged`, final gap ∞); the
//! critic's largest condition estimate over a run is 7·10¹⁵–2·10¹⁶.

#[path = "../tests/support/defaults_cases.rs"]
mod cases;

use cases::*;
use nac_algo::prelude::*;
use nac_policy::prelude::*;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |name: &str| args.iter().position(|a| a == name).map(|i| args[i + 1].clone());
    let has = |name: &str| args.iter().any(|a| a == name);
    let mut params = NacParams::default();
    if let Some(e) = get("--epsilon") {
        params.step = StepRule::KlBounded { epsilon: e.parse().unwrap() };
    }
    if let Some(a) = get("--alpha") {
        params.step = StepRule::Fixed { alpha: a.parse().unwrap() };
    }
    if let Some(n) = get("--min-samples") {
        params.convergence = ConvergenceTest::nc2008(n.parse().unwrap());
    }
    if let Some(d) = get("--delta") {
        params.solver = CriticSolver::Recursive { delta: d.parse().unwrap() };
    }
    if let Some(w) = get("--window") {
        // "h,degrees,min_samples"
        let v: Vec<f64> = w.split(',').map(|x| x.parse().unwrap()).collect();
        params.convergence = ConvergenceTest::Window {
            h: v[0] as usize,
            epsilon: v[1].to_radians(),
            min_samples: v[2] as usize,
        };
    }
    if let Some(b) = get("--beta") {
        params.beta = b.parse().unwrap();
    }
    if has("--exact") {
        params.solver = CriticSolver::Exact { ridge: 0.0 };
    }
    if let Some(n) = get("--rebuild") {
        params.rebuild_every = n.parse().unwrap();
    }
    if has("--no-residuals") {
        params.advantage_residuals = false;
    }
    let reversed = has("--reversed");
    let sigma_param = match get("--sigma").as_deref() {
        None | Some("nc2008") => SigmaParam::nc2008(),
        Some("log") => SigmaParam::Log,
        Some("direct") => SigmaParam::Direct,
        Some(o) => panic!("unknown sigma param {o}"),
    };
    let scale: Option<f64> = get("--scale").map(|s| s.parse().unwrap());
    let cp_scale: Option<f64> = get("--cp-scale").map(|s| s.parse().unwrap());
    let random: usize = get("--random").map_or(24, |s| s.parse().unwrap());
    let cartpoles: usize = get("--cartpoles").map_or(4, |s| s.parse().unwrap());
    let seed: u64 = get("--seed").map_or(11, |s| s.parse().unwrap());
    let run_seed: u64 = get("--run-seed").map_or(1, |s| s.parse().unwrap());
    let steps: usize = get("--steps").map_or(STEPS, |s| s.parse().unwrap());
    let quiet = has("--quiet");
    let only: Option<usize> = get("--only").map(|s| s.parse().unwrap());
    let per_unknown: Option<f64> = get("--per-unknown").map(|s| s.parse().unwrap());

    println!("params: {params:?}");
    println!(
        "sigma: {sigma_param:?}, basis scale {} (cart-pole {}), {steps} steps, seed {seed}/{run_seed}{}",
        scale.map_or("of the environment".into(), |s| s.to_string()),
        cp_scale.map_or("of the environment".into(), |s| s.to_string()),
        if reversed { ", REVERSED rewards (twin)" } else { "" }
    );
    let t0 = std::time::Instant::now();
    let cases = all_cases(seed, random, cartpoles);
    let mut gaps = Vec::new();
    let mut reach = Vec::new();
    let mut pass = 0;
    for (i, case) in cases.iter().enumerate() {
        if only.is_some_and(|o| o != i) {
            continue;
        }
        let s = if case.cartpole.is_some() { cp_scale } else { scale };
        let mut params = params;
        if let Some(c) = per_unknown {
            let (n, m) = (case.lqr.n(), case.lqr.m());
            let d = QuadraticBasis::new(n, 1.0).unwrap().dim() + m * n + m;
            let ms = (c * d as f64).round() as usize;
            params.convergence = match params.convergence {
                ConvergenceTest::OneStep { epsilon, .. } => {
                    ConvergenceTest::OneStep { epsilon, min_samples: ms }
                }
                ConvergenceTest::Window { epsilon, h, .. } => {
                    ConvergenceTest::Window { epsilon, h, min_samples: ms }
                }
                o => o,
            };
        }
        let setup = Setup { sigma_param, basis_scale: s, steps, reversed };
        let o = train(case, params, setup, run_seed + i as u64);
        let ok = o.gap <= TARGET_GAP;
        pass += ok as usize;
        gaps.push(o.gap);
        if let Some(r) = o.first_reach {
            reach.push(r as f64);
        }
        if !quiet {
            println!(
                "{:<26} gap0 {:>9.3e}  gap {:>9.2e}  best {:>9.2e}  gapσ {:>9.2e}  reach {:>6}  upd {:>4}  σ {:<18} cond {:>8.1e}  α~ {:>8.2e} proj {:>3} {} {}",
                case.name,
                o.gap0,
                o.gap,
                o.best_gap,
                o.gap_sigma,
                o.first_reach.map_or("-".into(), |r| r.to_string()),
                o.updates,
                format!("{:.3?}", o.final_sigma),
                o.max_condition,
                o.median_alpha,
                o.projected,
                o.reason.name(),
                if ok { "" } else { "FAIL" }
            );
        }
    }
    let mut sorted = gaps.clone();
    sorted.sort_by(f64::total_cmp);
    reach.sort_by(f64::total_cmp);
    let med = |v: &[f64]| if v.is_empty() { f64::NAN } else { v[v.len() / 2] };
    println!(
        "PASS {pass}/{}  gap median {:.2e} max {:.2e}  first-reach steps median {} max {}  ({:.1}s)",
        cases.len(),
        med(&sorted),
        sorted.last().copied().unwrap_or(f64::NAN),
        med(&reach),
        reach.last().copied().unwrap_or(f64::NAN),
        t0.elapsed().as_secs_f64()
    );
}
