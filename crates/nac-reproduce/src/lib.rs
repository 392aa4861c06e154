//! The paper's reproduction as a library: each study of Peters, Vijayakumar & Schaal (2003)
//! a function from its parameters to its result and its claims, with no file written and
//! nothing printed (the command `cargo xtask reproduce` shows the progress and writes the
//! files; `docs/reproduction.md` says what each study does).
//!
//! - [`fig1`]: vanilla against natural gradients on the 1-D LQR (Fig. 1);
//! - [`fig2`]: NAC against the true vanilla gradient on the cart-pole (Fig. 2), and its
//!   extension with transition noise;
//! - [`sec4`]: Bradtke's Q-learning, Sutton's actor-critic and SARSA as special cases
//!   (Section 4);
//! - [`endnote1`]: the all-action matrix equals the trajectory Fisher information (Endnote 1);
//! - [`motor`]: the motor-control scaling study's tables and figures (`docs/motor-control.md`);
//! - [`workloads`] and [`drift`]: the benchmarks' workloads and the recursive critic's drift
//!   study (`docs/performance.md`; the timing stays with `cargo xtask bench`).
//!
//! A study returns an [`ExperimentOutput`]: its [`Claim`]s (each compares two quantities
//! computed by different routes), its tables and figures as in-memory
//! [`Files`](nac_experiment::output::Files), its settings and a report section; [`report`]
//! turns the outputs into `summary.json`, `report.md` and `docs/results.md`.
//!
//! Every study is deterministic given its seed: independent trials run in parallel (rayon)
//! but each draws from its own `Pcg64` stream derived from the seed and the trial index
//! ([`rng_for`]), and results are gathered in trial order, so the outputs are the same bytes
//! whatever the thread count.
//!
//! ```
//! use nac_reproduce::{Experiment, Silent, run_study};
//!
//! let out = run_study(Experiment::Fig1, true, 2003, &Silent)?;
//! assert!(out.claims.iter().all(|c| c.pass));
//! assert!(out.files.get("fig1/toolbox_natural.svg").is_some());
//! # Ok::<(), String>(())
//! ```

pub mod claim;
pub mod drift;
pub mod endnote1;
pub mod fig1;
pub mod fig2;
pub mod motor;
pub mod progress;
pub mod report;
pub mod sec4;
pub mod workloads;

pub use claim::{Claim, ClaimKind, ExperimentOutput, median_opt};
pub use nac_experiment::rng_for;
pub use progress::{Progress, Silent};

/// The experiments, by the names the command line accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Experiment {
    /// Fig. 1: vanilla vs natural gradient on the 1-D LQR.
    Fig1,
    /// Fig. 2: NAC vs the true vanilla gradient on the Peters 2003 cart-pole.
    Fig2,
    /// Extension: Fig. 2 with transition noise of standard deviation 0.001.
    Fig2Noise,
    /// Section 4: Bradtke's Q-learning, Sutton's actor-critic and ε-soft SARSA.
    Sec4,
    /// Endnote 1: the all-action matrix equals the trajectory Fisher information.
    Endnote1,
}

impl Experiment {
    /// All experiments, in report order.
    pub const ALL: [Experiment; 5] =
        [Experiment::Fig1, Experiment::Fig2, Experiment::Fig2Noise, Experiment::Sec4, Experiment::Endnote1];

    /// The command-line name (also the output sub-folder).
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Fig1 => "fig1",
            Experiment::Fig2 => "fig2",
            Experiment::Fig2Noise => "fig2-noise",
            Experiment::Sec4 => "sec4",
            Experiment::Endnote1 => "endnote1",
        }
    }

    /// What the experiment shows, in a line (for the command line's help).
    pub fn about(self) -> &'static str {
        match self {
            Experiment::Fig1 => "Fig. 1: vanilla vs natural gradient on the 1-D LQR",
            Experiment::Fig2 => "Fig. 2: NAC vs the true vanilla gradient on the Peters 2003 cart-pole",
            Experiment::Fig2Noise => "Extension: Fig. 2 with transition noise of standard deviation 0.001",
            Experiment::Sec4 => {
                "Section 4: Bradtke's Q-learning, Sutton's actor-critic and epsilon-soft SARSA"
            }
            Experiment::Endnote1 => {
                "Endnote 1: the all-action matrix equals the trajectory Fisher information"
            }
        }
    }
}

impl std::str::FromStr for Experiment {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Experiment::ALL.into_iter().find(|e| e.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Experiment::ALL.iter().map(|e| e.name()).collect();
            format!("unknown experiment {s:?} (one of {})", names.join(", "))
        })
    }
}

/// Runs one study at the sizes of the full run or, with `quick`, of the CI run (seconds),
/// from the master `seed`, reporting its stages to `progress`.
pub fn run_study(
    experiment: Experiment,
    quick: bool,
    seed: u64,
    progress: &dyn Progress,
) -> Result<ExperimentOutput, String> {
    match experiment {
        Experiment::Fig1 => fig1::run(&fig1::Fig1Params::new(quick)),
        Experiment::Fig2 => fig2::run(&fig2::Fig2Settings::new(quick, false), seed, progress),
        Experiment::Fig2Noise => fig2::run(&fig2::Fig2Settings::new(quick, true), seed, progress),
        Experiment::Sec4 => sec4::run(&sec4::Sec4Params { quick, seed }),
        Experiment::Endnote1 => endnote1::run(&endnote1::Endnote1Params::new(quick), seed, progress),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nac_experiment::stream_seed;

    #[test]
    fn stream_seeds_differ_between_experiments_and_trials() {
        assert_ne!(stream_seed(1, "fig2-nac", 0), stream_seed(1, "fig2noise-nac", 0));
        assert_ne!(stream_seed(1, "fig2-nac", 0), stream_seed(1, "fig2-nac", 1));
        assert_eq!(median_opt(&[Some(1.0), None, Some(3.0)]), Ok(Some(3.0)));
        assert_eq!(median_opt(&[Some(1.0), None, None]), Ok(None));
        assert_eq!(median_opt(&[Some(1.0), Some(f64::NAN), None]), Err(()));
    }

    #[test]
    fn experiments_parse_from_their_names_only() {
        for e in Experiment::ALL {
            assert_eq!(e.name().parse::<Experiment>(), Ok(e));
        }
        let e = "fig3".parse::<Experiment>().unwrap_err();
        assert!(e.contains("fig3") && e.contains("fig2-noise"), "{e}");
    }
}

/// The code of `docs/reproduction.md`, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/reproduction.md")]
pub struct ReproductionGuide;
