//! `cpf-tracker`: the command-line front end of the workspace. A thin layer:
//! parse flags, call the libraries, print, exit. Every user error prints one
//! line `error: …` naming the file or flag and exits with code 2. Output
//! goes through [`console::say`]: a reader that closes the pipe early
//! (`cpf-tracker … | head -1`) ends the run quietly with code 0 instead of
//! a panic.

use clap::{Parser, Subcommand};

mod ablation_cmd;
mod arm_cmd;
mod block_order_cmd;
mod boxes_cmd;
mod common;
mod consistency_cmd;
mod console;
#[cfg(test)]
mod docs_commands;
mod filter_args;
mod import_cmd;
mod lg_cmd;
mod render_cmd;
mod simulate_cmd;
mod track_cmd;
mod track_out;

/// Real-time multi-object depth tracking with the Coordinate Particle Filter
/// (Wüthrich et al., ICRA 2015).
#[derive(Parser)]
#[command(name = "cpf-tracker", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a depth sequence (Kinect-like) with ground truth: moving boxes, or a robot (with --robot; boxes in front of it with --boxes).
    Simulate(simulate_cmd::Args),
    /// Track the boxes and robots of a recorded depth sequence.
    Track(Box<track_cmd::Args>),
    /// Import a ROS 2 bag or a BOP scene as a sequence directory.
    #[command(subcommand)]
    Import(import_cmd::Command),
    /// Render a scene file to a 16-bit depth PNG.
    Render(render_cmd::Args),
    /// Run one of the paper's experiments.
    #[command(subcommand)]
    Experiment(Experiment),
}

#[derive(Subcommand)]
enum Experiment {
    /// The paper's linear-Gaussian study: Kalman vs PF vs CPF (exact and Dirac).
    LinearGaussian(lg_cmd::Args),
    /// The paper's 1–12 box experiment: PF vs CPF at equal budget, RMSE vs dimensions.
    Boxes(boxes_cmd::Args),
    /// The real-data protocol: track recordings several times per filter, score each run against the mean of all runs.
    Consistency(consistency_cmd::Args),
    /// The paper's open question: does the CPF's block order (and grouping) matter?
    BlockOrder(block_order_cmd::Args),
    /// Which knobs matter: resampling, process model, occlusion chain, on the default and the harder scenes.
    Ablation(ablation_cmd::Args),
    /// The articulated experiment: PF vs CPF per joint vs CPF per limb on the 30-joint two-arm robot.
    Arm(arm_cmd::Args),
}

/// Help and version go to stdout with exit code 0; a flag error prints one
/// line (clap's first line, which names the flag) and exits with code 2.
fn exit_on_parse_error(e: clap::Error) -> ! {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => e.exit(),
        _ => {
            let text = e.render().to_string();
            let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
            let first = lines.next().unwrap_or("invalid arguments");
            let first = first.strip_prefix("error: ").unwrap_or(first);
            // A missing argument is named on the lines after the first.
            let missing: Vec<&str> = match e.kind() {
                ErrorKind::MissingRequiredArgument => {
                    lines.take_while(|l| !l.starts_with("Usage:")).collect()
                }
                _ => Vec::new(),
            };
            if missing.is_empty() {
                console::note(format_args!("error: {first} (see --help)"));
            } else {
                console::note(format_args!(
                    "error: {first} {} (see --help)",
                    missing.join(", ")
                ));
            }
            std::process::exit(2);
        }
    }
}

fn main() {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => exit_on_parse_error(e),
    };
    let result = match cli.command {
        Command::Simulate(a) => simulate_cmd::run(a),
        Command::Track(a) => track_cmd::run(*a),
        Command::Import(c) => import_cmd::run(c),
        Command::Render(a) => render_cmd::run(a),
        Command::Experiment(Experiment::LinearGaussian(a)) => lg_cmd::run(a),
        Command::Experiment(Experiment::Boxes(a)) => boxes_cmd::run(a),
        Command::Experiment(Experiment::Consistency(a)) => consistency_cmd::run(a),
        Command::Experiment(Experiment::BlockOrder(a)) => block_order_cmd::run(a),
        Command::Experiment(Experiment::Ablation(a)) => ablation_cmd::run(a),
        Command::Experiment(Experiment::Arm(a)) => arm_cmd::run(a),
    };
    if let Err(e) = result {
        if is_broken_pipe(&e) {
            // Whoever read stdout has gone: nothing is left to tell them.
            std::process::exit(0);
        }
        console::note(format_args!("error: {}", one_line(&e)));
        std::process::exit(2);
    }
}

/// Whether `e` (or one of its causes) is a write to a closed pipe.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// The error and its causes on one line, joined with ": ". The library
/// errors name their cause in their own message and also keep it as their
/// `source` (so programs can inspect it): a cause whose text the line
/// already holds is not repeated.
fn one_line(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if msg.is_empty() {
            msg = text;
        } else if !msg.contains(&text) {
            msg = format!("{msg}: {text}");
        }
    }
    msg.replace('\n', " ")
}
