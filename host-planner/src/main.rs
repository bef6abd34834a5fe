//! `dreamtonav`: the DreamToNav planner command line. See `dreamtonav --help`.
//!
//! Each subcommand lives in `cli/` as an `Args` struct with a `run` function; adding one is a
//! variant in [`cli::Command`] and a module. The work is the `host_planner` library's.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    cli::Cli::parse().command.run()
}
