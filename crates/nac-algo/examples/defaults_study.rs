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
//!   --scale S          QuadraticBasis scale    (default 1)
//!   --cp-scale S       basis scale on the cart-pole (default: --scale)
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
//! Findings (seeds 11–13, 48 random systems + 8 cart-pole starts each, 50 000 steps, pass =
//! gap ≤ 1%): every failure is a two-input system. The defaults (ε = 0.01, armed after 200
//! samples) pass 52, 54, 53 of 56; arming after 20·d samples passes 54, 55, 54; no variant
//! tried (10/20/40·d samples, smaller or larger ε, β = 0.5 or 0.9, ε/(1 + t/τ) for τ = 10–100,
//! Kesten's rule on the KL bound, rescaling the projected step to ε) passes all three seeds.
//! Why more samples do not help: when `w` is mostly noise, the KL step divides that noise out
//! again, so each update still moves the policy by ε whatever the batch size. The Fisher
//! metric is measured on visited states of size about σ ≈ 0.1, so a step of KL 0.01 can still
//! move the gain by about √(2ε) ≈ 0.14.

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
    let sigma_param = match get("--sigma").as_deref() {
        None | Some("nc2008") => SigmaParam::nc2008(),
        Some("log") => SigmaParam::Log,
        Some("direct") => SigmaParam::Direct,
        Some(o) => panic!("unknown sigma param {o}"),
    };
    let scale: f64 = get("--scale").map_or(1.0, |s| s.parse().unwrap());
    let cp_scale: f64 = get("--cp-scale").map_or(scale, |s| s.parse().unwrap());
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
        "sigma: {sigma_param:?}, basis scale {scale} (cart-pole {cp_scale}), {steps} steps, seed {seed}/{run_seed}"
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
        let o = train(case, params, sigma_param, s, steps, run_seed + i as u64);
        let ok = o.gap <= TARGET_GAP;
        pass += ok as usize;
        gaps.push(o.gap);
        if let Some(r) = o.first_reach {
            reach.push(r as f64);
        }
        if !quiet {
            println!(
                "{:<26} gap0 {:>9.3e}  gap {:>9.2e}  gapσ {:>9.2e}  reach {:>6}  upd {:>4}  σ {:<18} cond {:>8.1e}  α~ {:>8.2e} proj {:>3} {} {}",
                case.name,
                o.gap0,
                o.gap,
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
