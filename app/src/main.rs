//! `dorsal`: the workbench binary.

use clap::Parser;

/// Dorsal: a workbench for semi-autonomous prosthesis control with a depth camera on the hand.
#[derive(Debug, Parser)]
#[command(name = "dorsal", version, about)]
struct Cli {}

fn main() {
    let _cli = Cli::parse();
}
