//! Subcommands of the `knockopt` binary.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

mod batch;
mod check;
mod common;
mod demo;
mod estimate;
mod heuristic;
mod optimize;
mod reproduce;
mod simulate;
mod sweep;
mod tune;

/// knockopt: tune stiction compensation (Hägglund's knocker) for sticky control valves.
#[derive(Debug, Parser)]
#[command(name = "knockopt", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Validate a problem file and describe the loop in words.
    Check(check::Args),
    /// Simulate a loop with a knocker beside the knocker-off loop and print the metrics.
    Simulate(simulate::Args),
    /// Sweep a grid of knocker settings (a, tau, hk) and plot ISE reduction and wear.
    Sweep(sweep::Args),
    /// The paper's knocker heuristic (and Hägglund's defaults) for a stiction estimate.
    Heuristic(heuristic::Args),
    /// Search the Pareto front of ISE ratio, valve wear and pulse energy; recommend a setting.
    Optimize(optimize::Args),
    /// Optimise many loops (problem files, directories walked) in parallel; resumable, shardable.
    Batch(batch::Args),
    /// Combine the summaries of batch shards.
    Merge(batch::MergeArgs),
    /// Detect and quantify valve stiction from routine operating data (CSV of t, sp, pv, op).
    Estimate(estimate::Args),
    /// From plant data to a wear-aware knocker setting: estimate, build the loop, optimise.
    Tune(tune::Args),
    /// Run the whole framework on a bundled level loop: data, estimate, optimise, report.
    Demo(demo::Args),
    /// Regenerate REPRODUCTION.md: the paper's tables and findings beside ours.
    Reproduce(reproduce::Args),
}

/// Parse arguments, run, and return the exit code (0 ok, 1 error, 2 usage).
pub fn run() -> i32 {
    // A negative number after a flag is that flag's value (`--variability-cost -1`), so
    // that the flag's own check names it and says what is allowed; clap would otherwise
    // read `-1` as an unknown flag and suggest `-- -1`, which passes it as a file.
    let command = Cli::command().mut_subcommands(|sc| {
        sc.mut_args(|a| {
            if a.get_action().takes_values() {
                a.allow_negative_numbers(true)
            } else {
                a
            }
        })
    });
    let cli = Cli::from_arg_matches(&command.get_matches()).unwrap_or_else(|e| e.exit());
    let res = match cli.cmd {
        Cmd::Check(a) => check::run(a),
        Cmd::Simulate(a) => simulate::run(a),
        Cmd::Sweep(a) => sweep::run_cli(a),
        Cmd::Heuristic(a) => heuristic::run(a),
        Cmd::Reproduce(a) => reproduce::run(a),
        Cmd::Estimate(a) => estimate::run(a),
        Cmd::Tune(a) => tune::run(a),
        Cmd::Demo(a) => demo::run(a),
        Cmd::Optimize(a) => optimize::run(a),
        Cmd::Batch(a) => batch::run(a),
        Cmd::Merge(a) => batch::merge(a),
    };
    match res {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            1
        }
    }
}
