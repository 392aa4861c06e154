//! `cargo xtask bench [--out DIR] [--repeats N] [--only nac|env|critic|arm|sweep|drift] [--quick]`: the headline performance figures of
//! issue 7, written to `DIR/bench.json` (default `target/bench/`).
//!
//! Every figure is the **median over `N` repeats** (default 7) of one timed, single-threaded
//! run, so a noisy shared machine moves it little; the minimum and maximum are reported
//! beside it. The workloads (documented in `docs/performance.md`):
//!
//! - `nac_steps_per_sec`: the executor running [`Nac`](nac_algo::Nac) end to end on `CartPoleLinear::peters2003()`
//!   (noise-free, the paper's Fig. 2 setting): `QuadraticBasis::new(4, 0.1)` (11 value
//!   features) + 5 policy parameters, so d = 16; `LinearGaussian` with
//!   `SigmaParam::nc2008()` from `K = K*·[1.3, 0.8, 1.2, 0.7]`, `σ = 0.7`; `ConvergenceTest::nc2008(200)`,
//!   `α = 30`, `β = 0`, `λ = 0`, critic `Recursive { delta: 1e-12 }`. Also reported: the same
//!   with transition noise sd 0.001 and with the exact critic (`Exact { ridge: 1e-9 }`).
//! - `env_steps_per_sec`: `CartPoleLinear::peters2003().with_noise_sd(0.001)` stepped under the
//!   deterministic feedback `u = K*x`, resetting on truncation.
//! - `critic_update_ns`: one [`LstdQ::observe`](nac_algo::LstdQ::observe) + [`LstdQ::solve`](nac_algo::LstdQ::solve) of the recursive critic
//!   (Sherman–Morrison) at d = 16, 64, 256 (d/2 value + d/2 compatible features, drawn once
//!   from `U(−1, 1)` into a pool of 64 transitions that is cycled), in nanoseconds.
//! - `arm_steps_per_sec` (N = 2, 7) and `arm_episode_us` (N = 2, 7, 10): whole deterministic
//!   episodes of `nac_motor::PrimitiveEpisode::evaluate` on `ReachParams::reaching(N)` (100
//!   control steps at 100 Hz, RK4 at 400 Hz for N ≤ 5 and 800 Hz above) with
//!   `DmpParams::with_basis(10)` and the default gains, θ drawn once from `U(−0.2, 0.2)`
//!   (seed `(N, 9)`): per control step the desired state (`O(NK)`), the PD torque, the RK4
//!   substeps and the reward; steps/s = control steps per second. `arm_ratio_to_env`: N = 2
//!   and N = 7 steps/s over `env_steps_per_sec` of the same run.
//! - `--only sweep`: trials/s of the shipped sweep `docs/sweeps/fig2-alpha.toml` at 1 and 2
//!   threads, by the wall clock, into `DIR/sweep-bench.json` (not part of `bench.json`).

use nac_algo::lstd_q::CriticSolver;
use nac_algo::{Budget, Termination};
use nac_experiment::output::write_atomic;
use nac_reproduce::workloads::{ArmWorkload, CriticWorkload, EnvWorkload, POOL, nac_workload};
use rand_pcg::Pcg64;
use serde::Serialize;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

/// Environment steps per timed NAC run.
/// (2 M steps ≈ 0.5 s: the on-CPU clock of `/proc/thread-self/schedstat` advances in scheduler ticks
/// of a few milliseconds here, so a run of 0.1 s would be quantized to ±4%.)
const NAC_STEPS: usize = 2_000_000;
/// Environment steps per timed environment run.
const ENV_STEPS: usize = 20_000_000;
/// Critic updates per timed run are `CRITIC_WORK / d²` (about 0.3 s at any d).
const CRITIC_WORK: usize = 200_000_000;
/// The critic dimensions measured.
const CRITIC_DIMS: [usize; 3] = [16, 64, 256];

/// Median, minimum and maximum of the repeats.
#[derive(Debug, Clone, Copy, Serialize)]
struct Spread {
    median: f64,
    min: f64,
    max: f64,
}

impl Spread {
    fn of(mut v: Vec<f64>) -> Self {
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
        Self { median, min: v[0], max: v[n - 1] }
    }
}

/// `critic_update_ns`, keyed by d in the order.
#[derive(Debug, Serialize)]
struct ByDim {
    #[serde(rename = "16")]
    d16: f64,
    #[serde(rename = "64")]
    d64: f64,
    #[serde(rename = "256")]
    d256: f64,
}

#[derive(Debug, Serialize)]
struct Machine {
    cpu_model: String,
    logical_cores: usize,
    threads_used: usize,
    rustc: String,
    os: String,
    profile: &'static str,
}

/// `arm_steps_per_sec` keyed by N.
#[derive(Debug, Serialize)]
struct ArmSteps {
    #[serde(rename = "2")]
    n2: f64,
    #[serde(rename = "7")]
    n7: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    nac_steps_per_sec: f64,
    env_steps_per_sec: f64,
    /// Control steps/s of the planar arm's reaching episodes at N = 2 and N = 7.
    arm_steps_per_sec: ArmSteps,
    /// Microseconds per 100-step episode at N = 2, 7, 10.
    arm_episode_us: serde_json::Value,
    /// `arm_steps_per_sec / env_steps_per_sec` of the same run.
    arm_ratio_to_env: serde_json::Value,
    critic_update_ns: ByDim,
    /// `t(4d)/t(d)`: 16 for O(d²), 64 for O(d³).
    critic_ratio_per_quadrupling: serde_json::Value,
    repeats: usize,
    timing: &'static str,
    details: serde_json::Value,
    machine: Machine,
    targets: serde_json::Value,
}

/// Which workloads to run and how long (`--only`, `--quick`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Only {
    /// The NAC learner (recursive critic, noise-free) only.
    Nac,
    /// The environment step only.
    Env,
    /// The critic update at d = 16, 64, 256 only.
    Critic,
    /// The planar arm's episodes at N = 2, 7, 10 only.
    Arm,
    /// Sweep throughput (trials/s) of docs/sweeps/fig2-alpha.toml at 1 and 2 threads, into
    /// `DIR/sweep-bench.json`.
    Sweep,
    /// The recursive critic's drift against a fresh inverse for rebuild intervals 25 … never,
    /// into `DIR/drift.json` (`nac_reproduce::drift`).
    Drift,
}

/// `cargo xtask bench --instructions [--quick]`: instructions per NAC step (d = 16, recursive
/// critic, the `--only nac` workload), counted by `valgrind --tool=callgrind` (deterministic,
/// unlike the clock). This binary runs `bench --only nac --repeats 1` and `--repeats 2` under
/// callgrind; the two differ by exactly one run of the workload (the warm-up and the setup are
/// in both), so the difference of the two totals over that run's steps is the cost of a step.
/// Writes `out/instructions.json`; the kernel path is the default one (see
/// `nac_linalg::simd`).
pub fn instructions_per_nac_step(out: &Path, quick: bool) -> Result<String, String> {
    let exe = std::env::current_exe().map_err(|e| format!("current executable: {e}"))?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let steps = NAC_STEPS / if quick { 20 } else { 1 };
    let mut totals = Vec::new();
    for repeats in [1, 2] {
        let file = out.join(format!("callgrind.nac.r{repeats}.out"));
        let mut cmd = std::process::Command::new("valgrind");
        cmd.arg("--tool=callgrind").arg(format!("--callgrind-out-file={}", file.display())).arg(&exe);
        cmd.args(["bench", "--only", "nac", "--repeats", &repeats.to_string()]);
        if quick {
            cmd.arg("--quick");
        }
        let status = cmd
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .map_err(|e| format!("valgrind could not be started ({e}); install valgrind"))?;
        if !status.success() {
            return Err(format!("valgrind --tool=callgrind failed ({status})"));
        }
        let text = std::fs::read_to_string(&file).map_err(|e| format!("{}: {e}", file.display()))?;
        let total: u64 = text
            .lines()
            .find_map(|l| l.strip_prefix("summary:"))
            .and_then(|v| v.split_whitespace().next()?.parse().ok())
            .ok_or_else(|| format!("{}: no `summary:` line", file.display()))?;
        totals.push(total);
    }
    let per_step = (totals[1] as f64 - totals[0] as f64) / steps as f64;
    let report = serde_json::json!({
        "instructions_per_nac_step": per_step,
        "callgrind_totals": {"repeats_1": totals[0], "repeats_2": totals[1]},
        "steps_per_run": steps,
        "kernel_path": format!("{:?}", nac_linalg::simd::default_path()),
        "native_instruction_set": nac_linalg::simd::native_instruction_set(),
        "machine": machine(),
    });
    let path = out.join("instructions.json");
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    write_atomic(&path, (json + "\n").as_bytes())?;
    Ok(format!(
        "NAC (d = 16, recursive critic): {per_step:.0} instructions per step (callgrind, {steps} steps, native \
         instruction set {}); wrote {}",
        nac_linalg::simd::native_instruction_set(),
        out.join("instructions.json").display()
    ))
}

/// Runs the measurements, writes `out/bench.json` and returns a human-readable summary.
///
/// `only` runs one workload without writing `bench.json` (for profiling, e.g. under
/// `valgrind --tool=callgrind`); `quick` divides every run's length by 20.
pub fn run(out: &Path, repeats: usize, only: Option<Only>, quick: bool) -> Result<String, String> {
    if repeats == 0 {
        return Err("--repeats must be at least 1".into());
    }
    let scale = if quick { 20 } else { 1 };
    let recursive = CriticSolver::Recursive { delta: 1e-12 };
    match only {
        Some(Only::Nac) => {
            let s = Spread::of(rep(repeats, || nac_steps_per_sec(0.0, recursive, NAC_STEPS / scale))?);
            return Ok(format!("NAC (recursive critic, d = 16): {:.3e} steps/s", s.median));
        }
        Some(Only::Env) => {
            let s = Spread::of(rep(repeats, || env_steps_per_sec(ENV_STEPS / scale))?);
            return Ok(format!("env (peters2003, noise 0.001): {:.3e} steps/s", s.median));
        }
        Some(Only::Sweep) => return sweep_throughput(out, repeats, quick),
        Some(Only::Drift) => return drift(out, quick),
        Some(Only::Arm) => {
            let mut line = String::from("arm episodes (reaching, K = 10):");
            for n in ARM_LINKS {
                let s = Spread::of(rep(repeats, || arm_episode_us(n, ARM_EPISODES / scale))?);
                line += &format!(" N={n} {:.1} us ({:.3e} steps/s)", s.median, 100.0 / (s.median * 1e-6));
            }
            return Ok(line);
        }
        Some(Only::Critic) => {
            let mut line = String::from("critic observe+solve:");
            for d in CRITIC_DIMS {
                let s = Spread::of(rep(repeats, || critic_update_ns(d, CRITIC_WORK / scale))?);
                line += &format!(" d={d} {:.0} ns", s.median);
            }
            return Ok(line);
        }
        None => {}
    }
    let nac = Spread::of(rep(repeats, || nac_steps_per_sec(0.0, recursive, NAC_STEPS / scale))?);
    let nac_noisy = Spread::of(rep(repeats, || nac_steps_per_sec(0.001, recursive, NAC_STEPS / scale))?);
    let nac_exact = Spread::of(rep(repeats, || {
        nac_steps_per_sec(0.0, CriticSolver::Exact { ridge: 1e-9 }, NAC_STEPS / scale)
    })?);
    let env = Spread::of(rep(repeats, || env_steps_per_sec(ENV_STEPS / scale))?);
    let arm: Vec<Spread> = ARM_LINKS
        .iter()
        .map(|&n| rep(repeats, || arm_episode_us(n, ARM_EPISODES / scale)).map(Spread::of))
        .collect::<Result<_, _>>()?;
    // control steps per second from the microseconds per 100-step episode
    let arm_sps = |s: &Spread| 100.0 / (s.median * 1e-6);
    let mut critic = Vec::new();
    for d in CRITIC_DIMS {
        critic.push(Spread::of(rep(repeats, || critic_update_ns(d, CRITIC_WORK / scale))?));
    }
    let report = Report {
        nac_steps_per_sec: nac.median,
        env_steps_per_sec: env.median,
        arm_steps_per_sec: ArmSteps { n2: arm_sps(&arm[0]), n7: arm_sps(&arm[1]) },
        arm_episode_us: serde_json::json!({ "2": arm[0].median, "7": arm[1].median, "10": arm[2].median }),
        arm_ratio_to_env: serde_json::json!({
            "2": arm_sps(&arm[0]) / env.median,
            "7": arm_sps(&arm[1]) / env.median,
        }),
        critic_update_ns: ByDim { d16: critic[0].median, d64: critic[1].median, d256: critic[2].median },
        critic_ratio_per_quadrupling: serde_json::json!({
            "16->64": critic[1].median / critic[0].median,
            "64->256": critic[2].median / critic[1].median,
        }),
        repeats,
        timing: clock_kind(),
        details: serde_json::json!({
            "nac_steps_per_sec": nac,
            "nac_noisy_steps_per_sec": nac_noisy,
            "nac_exact_critic_steps_per_sec": nac_exact,
            "env_steps_per_sec": env,
            "critic_update_ns": { "16": critic[0], "64": critic[1], "256": critic[2] },
            "arm_episode_us": { "2": arm[0], "7": arm[1], "10": arm[2] },
            "arm_episodes_per_run": ARM_EPISODES / scale,
            "nac_steps_per_run": NAC_STEPS / scale,
            "env_steps_per_run": ENV_STEPS / scale,
        }),
        machine: machine(),
        targets: serde_json::json!({
            "nac_steps_per_sec": 2.0e6,
            "env_steps_per_sec": 2.0e7,
            "critic_ratio_per_quadrupling": "near 16 (O(d^2)), far from 64",
        }),
    };
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let path = out.join("bench.json");
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    write_atomic(&path, (json + "\n").as_bytes()).map_err(|e| format!("cannot write bench.json: {e}"))?;
    Ok(format!(
        "NAC (recursive critic, d = 16): {:.3e} steps/s   [noise 0.001: {:.3e}; exact critic: {:.3e}]\n\
         env (peters2003, noise 0.001): {:.3e} steps/s\n\
         arm episodes: N=2 {:.1} us ({:.3e} steps/s), N=7 {:.1} us ({:.3e} steps/s), N=10 {:.1} us\n\
         critic observe+solve: d=16 {:.0} ns, d=64 {:.0} ns, d=256 {:.0} ns (ratios {:.1}, {:.1})\n\
         medians of {repeats} repeats; wrote {}",
        nac.median,
        nac_noisy.median,
        nac_exact.median,
        env.median,
        arm[0].median,
        arm_sps(&arm[0]),
        arm[1].median,
        arm_sps(&arm[1]),
        arm[2].median,
        critic[0].median,
        critic[1].median,
        critic[2].median,
        critic[1].median / critic[0].median,
        critic[2].median / critic[1].median,
        path.display()
    ))
}

/// The sweep of the throughput benchmark.
const SWEEP_FILE: &str = "docs/sweeps/fig2-alpha.toml";

/// Sweep throughput at 1 and 2 threads (wall clock: the work is spread over threads): the
/// whole `Sweep::run` into a fresh directory (trials and their directories, files synced),
/// and the trials alone in memory. Repeats alternate 1 and 2 threads so that a change of the
/// machine's load affects both alike; medians are reported with min and max.
fn sweep_throughput(out: &Path, repeats: usize, quick: bool) -> Result<String, String> {
    use nac_experiment::sweep::{RunOptions, Shard, Sweep};
    use rayon::prelude::*;
    let file = crate::project_root().join(SWEEP_FILE);
    let mut src =
        std::fs::read_to_string(&file).map_err(|e| format!("cannot read {}: {e}", file.display()))?;
    if quick {
        src = src.replace("max_steps = 36000", "max_steps = 1800").replace("seeds = 10", "seeds = 2");
    }
    let sweep = Sweep::from_toml(&src, SWEEP_FILE).map_err(|e| e.to_string())?;
    let n = sweep.trials().len();
    // the machine's load (other processes competing for the cores) before and after
    let load = || std::fs::read_to_string("/proc/loadavg").map(|s| s.trim().to_string()).unwrap_or_default();
    let load_before = load();
    let scratch = out.join("sweep-bench-scratch");
    let pools: Vec<rayon::ThreadPool> = [1, 2]
        .iter()
        .map(|&t| rayon::ThreadPoolBuilder::new().num_threads(t).build().map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()?;
    let (mut full, mut mem) = ([Vec::new(), Vec::new()], [Vec::new(), Vec::new()]);
    for r in 0..=repeats {
        for (i, pool) in pools.iter().enumerate() {
            let _ = std::fs::remove_dir_all(&scratch);
            let t = Instant::now();
            let report = pool.install(|| sweep.run(&scratch, Shard::ALL, &RunOptions::default()));
            let secs = t.elapsed().as_secs_f64();
            let report = report.map_err(|e| e.to_string())?;
            if report.ran != n || report.errors != 0 {
                return Err(format!(
                    "the benchmark sweep ran {} of {n} trials, {} errors",
                    report.ran, report.errors
                ));
            }
            let t = Instant::now();
            let ok = pool.install(|| {
                (0..n)
                    .into_par_iter()
                    .map(|k| sweep.run_trial(k, None).map(|o| o.updates))
                    .collect::<Result<Vec<_>, _>>()
            });
            let secs_mem = t.elapsed().as_secs_f64();
            ok.map_err(|e| e.to_string())?;
            if r > 0 {
                // repeat 0 is the warm-up
                full[i].push(n as f64 / secs);
                mem[i].push(n as f64 / secs_mem);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    let [f1, f2] = full.map(Spread::of);
    let [m1, m2] = mem.map(Spread::of);
    let mut m = machine();
    m.threads_used = 2;
    let report = serde_json::json!({
        "sweep": SWEEP_FILE,
        "trials": n,
        "quick": quick,
        "repeats": repeats,
        "timing": "wall clock",
        "sweep_trials_per_sec": { "1": f1, "2": f2, "ratio_2_over_1": f2.median / f1.median },
        "in_memory_trials_per_sec": { "1": m1, "2": m2, "ratio_2_over_1": m2.median / m1.median },
        "target_ratio": 1.8,
        "loadavg_before": load_before,
        "loadavg_after": load(),
        "machine": m,
    });
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let path = out.join("sweep-bench.json");
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    write_atomic(&path, (json + "\n").as_bytes())?;
    Ok(format!(
        "sweep {SWEEP_FILE} ({n} trials): {:.1} trials/s on 1 thread, {:.1} on 2 (ratio {:.2}); \
         trials alone in memory: {:.1} / {:.1} (ratio {:.2})\nmedians of {repeats} repeats; wrote {}",
        f1.median,
        f2.median,
        f2.median / f1.median,
        m1.median,
        m2.median,
        m2.median / m1.median,
        path.display()
    ))
}

/// Times one run: by the thread's own on-CPU time where Linux reports it
/// (`/proc/thread-self/schedstat`, nanoseconds), so that time slices lost to other
/// processes on a shared machine do not count; by the wall clock elsewhere.
struct Clock {
    wall: Instant,
    cpu_ns: Option<u64>,
}

impl Clock {
    fn start() -> Self {
        Self { cpu_ns: thread_cpu_ns(), wall: Instant::now() }
    }

    fn seconds(&self) -> f64 {
        let wall = self.wall.elapsed().as_secs_f64();
        match (self.cpu_ns, thread_cpu_ns()) {
            (Some(a), Some(b)) if b > a => (b - a) as f64 * 1e-9,
            _ => wall,
        }
    }
}

fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat").ok()?.split_whitespace().next()?.parse().ok()
}

/// What the figures are timed by (recorded in `bench.json`).
fn clock_kind() -> &'static str {
    if thread_cpu_ns().is_some_and(|t| t > 0) {
        "thread on-CPU time (/proc/thread-self/schedstat)"
    } else {
        "wall clock"
    }
}

fn rep(repeats: usize, mut f: impl FnMut() -> Result<f64, String>) -> Result<Vec<f64>, String> {
    f()?; // warm-up: page in code and data, settle the clock
    (0..repeats).map(|_| f()).collect()
}

fn nac_steps_per_sec(noise_sd: f64, solver: CriticSolver, steps: usize) -> Result<f64, String> {
    let (env, mut nac) = nac_workload(noise_sd, solver, None)?;
    let mut rng = Pcg64::new(42, 1);
    let start = Clock::start();
    let summary = nac_algo::run(&mut nac, &env, &mut rng, Budget::steps(steps));
    let secs = start.seconds();
    if summary.reason != Termination::StepBudget {
        return Err(format!(
            "the NAC benchmark run (noise sd {noise_sd}, {solver:?}) ended early: {:?} after {} steps",
            summary.reason, summary.steps
        ));
    }
    black_box(&nac);
    Ok(summary.steps as f64 / secs)
}

/// `peters2003` with noise sd 0.001 under `u = K*x`, resetting on truncation.
fn env_steps_per_sec(steps: usize) -> Result<f64, String> {
    let mut env = EnvWorkload::new()?;
    let start = Clock::start();
    env.run(steps);
    Ok(steps as f64 / start.seconds())
}

/// The arm sizes of the arm workload.
const ARM_LINKS: [usize; 3] = [2, 7, 10];
/// Episodes per timed arm run (about 0.1–0.5 s).
const ARM_EPISODES: usize = 2_000;

/// Microseconds per deterministic reaching episode of `N` links (module docs).
fn arm_episode_us(n: usize, episodes: usize) -> Result<f64, String> {
    let arm = ArmWorkload::new(n)?;
    let start = Clock::start();
    arm.run(episodes)?;
    Ok(start.seconds() * 1e6 / episodes as f64)
}

/// One recursive-critic `observe` + `solve` at dimension `d`, in nanoseconds.
fn critic_update_ns(d: usize, work: usize) -> Result<f64, String> {
    let mut critic = CriticWorkload::new(d)?;
    let iters = (work / (d * d)).max(POOL);
    let start = Clock::start();
    let failures = critic.run(iters);
    let secs = start.seconds();
    if failures > 0 {
        return Err(format!("critic benchmark at d = {d}: {failures} of {iters} updates failed"));
    }
    Ok(secs * 1e9 / iters as f64)
}

/// The drift study (`nac_reproduce::drift`) into `out/drift.json`.
fn drift(out: &Path, quick: bool) -> Result<String, String> {
    let (mut report, text) = nac_reproduce::drift::run(quick)?;
    report["machine"] = cpu_model().into();
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let path = out.join("drift.json");
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    write_atomic(&path, (json + "\n").as_bytes())?;
    Ok(text + &format!("wrote {}", path.display()))
}

/// The CPU's model name from `/proc/cpuinfo` ("unknown" where there is none).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

fn machine() -> Machine {
    let cpu_model = cpu_model();
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let rustc = std::process::Command::new(rustc)
        .arg("--version")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into());
    let os = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| format!("{} {}", std::env::consts::OS, s.trim()))
        .unwrap_or_else(|_| std::env::consts::OS.into());
    Machine {
        cpu_model,
        logical_cores: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        threads_used: 1,
        rustc,
        os,
        profile: if cfg!(debug_assertions) { "debug" } else { "release" },
    }
}
