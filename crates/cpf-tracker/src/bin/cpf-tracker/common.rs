//! What the experiment commands share: list flags, the `--shard`/`--merge`
//! mode, the progress bar and the lines they print when done.

use std::path::PathBuf;

use cpf_tracker::experiments::shard::Mode;
use indicatif::{ProgressBar, ProgressStyle};

/// Parses a comma-separated list flag; one error line naming the flag.
pub fn parse_list<T: std::str::FromStr>(flag: &str, items: &[String]) -> anyhow::Result<Vec<T>> {
    let items: Vec<&str> = items
        .iter()
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
        .collect();
    if items.is_empty() {
        anyhow::bail!("--{flag}: the list is empty");
    }
    items
        .iter()
        .map(|s| {
            s.parse::<T>()
                .map_err(|_| anyhow::anyhow!("--{flag}: cannot parse {s:?}"))
        })
        .collect()
}

/// The mode `--shard`, `--merge` and `--force` ask for; one error line
/// naming the flag.
pub fn mode(shard: Option<&str>, merge: bool, force: bool) -> anyhow::Result<Mode> {
    Mode::from_flags(shard, merge, force).map_err(|e| anyhow::anyhow!("--{e}"))
}

/// A progress bar drawn with `template` (hidden with `--quiet`).
pub fn progress_bar(quiet: bool, template: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// The name of the run in the summary line: `what`, and for a shard
/// `what, shard K/N`.
pub fn run_name(what: &str, mode: Mode) -> String {
    match mode {
        Mode::Shard(s) => format!("{what}, shard {s}"),
        _ => what.to_string(),
    }
}

/// For a shard, the line saying how many `units` (e.g. `cells`) it left
/// to the others and that it wrote no summary; nothing otherwise.
pub fn print_shard_note(mode: Mode, left: usize, units: &str) -> anyhow::Result<()> {
    if let Mode::Shard(s) = mode {
        crate::console::say(format_args!(
            "shard {s}: {left} {units} left to the other shards; no summary written (run with --merge once every shard has finished)"
        ))?;
    }
    Ok(())
}

/// One `wrote PATH` line per file written.
pub fn print_written(paths: &[PathBuf]) -> anyhow::Result<()> {
    for p in paths {
        crate::console::say(format_args!("wrote {}", p.display()))?;
    }
    Ok(())
}
