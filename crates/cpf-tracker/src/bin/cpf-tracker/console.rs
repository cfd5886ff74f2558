//! Where the command line prints: results to stdout ([`say`]), notes and
//! the error line to stderr ([`note`]), neither panicking on a closed pipe.

/// Prints one line to stdout. Unlike `println!`, which panics when stdout
/// is a closed pipe, the write error is returned (and `main` treats a
/// broken pipe as a clean exit).
pub fn say(line: std::fmt::Arguments<'_>) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")
        .and_then(|()| out.flush())
        .map_err(anyhow::Error::from)
}

/// Prints one line to stderr (messages beside the results: progress notes,
/// warnings, the error line). Unlike `eprintln!`, which panics when stderr
/// is closed, a failed write is ignored: there is nobody left to tell.
pub fn note(line: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{line}").and_then(|()| err.flush());
}
