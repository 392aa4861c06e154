//! `cargo xtask`: the command-line entry points of nac.
//!
//! Subcommands: `analyze FILE` (an LQR question answered by the exact oracle). Further
//! subcommands (`reproduce`, `bench`, `run`) are added by their issues.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

mod analyze;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "nac: Natural Actor-Critic reproduction and tools")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Answer an LQR question (J, gradient, Fisher, natural gradient, optimum) from a JSON file.
    Analyze {
        /// Path of the JSON file.
        file: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Analyze { file } => analyze::run(&file).map(|out| println!("{out}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}
