//! The documentation against the command line's own definitions.
//!
//! [`documented_commands_parse`] parses every `cpf-tracker` command that the
//! documentation shows with [`Cli`] itself, so a renamed flag or subcommand
//! cannot leave a stale command behind. The documentation is `README.md`,
//! every `docs/*.md`, every `crates/*/README.md` and `datasets/README.md`
//! (paths from the workspace root).
//!
//! A command is:
//!
//! * a line of a fenced code block whose info string is empty or a shell
//!   (`sh`, `bash`, `shell`, `console`, `zsh`); backslash-continued lines
//!   are joined, a trailing `# comment` is dropped, and in a block that has
//!   `$ ` prompts only the prompted lines count (the others are output);
//! * an inline code span (`` `…` ``, also across a line break).
//!
//! Each is cut into commands at unquoted `;`, `&&` and `||`, and each of
//! those ends at an unquoted `|`, `>`, `<` or `&` (a redirection's file
//! descriptor, as in `2>&1`, goes too). A shell variable (`$X`, `${X}`)
//! becomes its value where the file set it before (`X=value` as a command
//! of its own, or the first value of `for X in …`), otherwise `1`, as does
//! GNU parallel's `{}`; the command is then split into words as a POSIX
//! shell does. It invokes the CLI when its first word is
//! `cpf-tracker` (or a path to it in a build or `bin` directory, such as
//! `target/release/cpf-tracker`) or it is `cargo run` with only
//! `--release`/`-r`, `-q`, `--locked`, `--offline`, `--frozen` and
//! `-p`/`--package`/`--bin cpf-tracker` before its `--`; before that may
//! stand environment assignments (`RAYON_NUM_THREADS=1`), `do`, `then` or
//! `else`, and wrappers
//! (`time`, `nice`, `env`, `nohup`, `parallel`, `taskset`) with their
//! options. After `parallel` the command ends at `:::`. A quoted word that
//! is itself such a command (`sbatch --wrap "cpf-tracker …"`) is checked as
//! one.
//!
//! Not checked:
//!
//! * commands containing an ellipsis (`…` or `...`): fragments, such as
//!   `track … --seed S`, not commands;
//! * the program's name alone (`cpf-tracker`, `cargo run --release --`);
//! * `cpf-tracker` followed only by a subcommand's name
//!   (`cpf-tracker track`, `cpf-tracker experiment boxes`): a reference to
//!   it in prose. The subcommand must exist; with a wrapper or assignment
//!   before it (`time cpf-tracker experiment boxes`) it is a command, and
//!   checked.
//!
//! Each command is parsed with `Cli::try_parse_from`; `--help` and
//! `--version` count as parsing. The test fails listing every command that
//! does not parse, with its `file:line` and clap's error, and also when it
//! finds fewer than [`MIN_COMMANDS`] commands, so that it cannot pass by
//! finding none.
//!
//! [`no_internal_references`] checks the same files and the long `--help`
//! of every subcommand for references to the project's internal process
//! (see [`internal_references`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use clap::{CommandFactory, Parser};
use regex::Regex;

use super::Cli;

/// The fewest CLI commands the documentation must show.
const MIN_COMMANDS: usize = 10;

/// A piece of shell text found in markdown: a logical line of a code block
/// or an inline code span.
#[derive(Debug, Clone, PartialEq)]
struct Snippet {
    /// 1-based line of its start in the file.
    line: usize,
    /// The text (continuations joined, prompt and comment removed).
    text: String,
}

/// A command of the docs that invokes the CLI.
#[derive(Debug, Clone, PartialEq)]
enum Classified {
    /// An invocation with an ellipsis: a fragment, not checked.
    Fragment(String),
    /// An invocation whose quotes do not balance.
    Unsplittable(String),
    /// An invocation: the command as written and how it calls the CLI.
    Args(String, Invocation),
}

/// The workspace root.
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The markdown files checked (relative to the workspace root), in a fixed
/// order: `README.md`, `docs/*.md`, `crates/*/README.md`,
/// `datasets/README.md`; `CHANGELOG.md` is not among them.
fn doc_files(root: &Path) -> Vec<PathBuf> {
    let sorted = |dir: &Path| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        v.sort();
        v
    };
    let mut files = vec![PathBuf::from("README.md")];
    files.extend(
        sorted(&root.join("docs"))
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "md"))
            .filter_map(|p| p.file_name().map(|n| Path::new("docs").join(n))),
    );
    files.extend(sorted(&root.join("crates")).into_iter().filter_map(|p| {
        let name = p.file_name()?;
        let readme = Path::new("crates").join(name).join("README.md");
        root.join(&readme).is_file().then_some(readme)
    }));
    if root.join("datasets/README.md").is_file() {
        files.push(PathBuf::from("datasets/README.md"));
    }
    files
}

/// Reads `rel` under `root`; a file the test cannot read fails it.
fn read_doc(root: &Path, rel: &Path) -> String {
    std::fs::read_to_string(root.join(rel))
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", rel.display()))
}

/// The opening fence of a fenced code block: its character, length and
/// info string.
fn fence_open(line: &str) -> Option<(char, usize, &str)> {
    let c = line.chars().next().filter(|&c| c == '`' || c == '~')?;
    let n = line.chars().take_while(|&x| x == c).count();
    (n >= 3).then(|| (c, n, line[n..].trim()))
}

/// Whether `line` closes a block opened with `n` × `c`.
fn fence_closes(line: &str, c: char, n: usize) -> bool {
    let m = line.chars().take_while(|&x| x == c).count();
    m >= n && line[m..].trim().is_empty()
}

/// Whether a code block with info string `info` holds shell commands.
fn is_shell(info: &str) -> bool {
    let lang = info.split_whitespace().next().unwrap_or("");
    matches!(lang, "" | "sh" | "bash" | "shell" | "console" | "zsh")
}

/// `(index, char, quoted)` of every character of `s`, by POSIX quoting
/// (single quotes, double quotes, backslash escapes).
fn quoting(s: &str) -> Vec<(usize, char, bool)> {
    let (mut single, mut double, mut escaped) = (false, false, false);
    s.char_indices()
        .map(|(i, c)| {
            let quoted = single || double || escaped;
            if escaped {
                escaped = false;
            } else if single {
                single = c != '\'';
            } else if c == '\\' {
                escaped = true;
            } else if double {
                double = c != '"';
            } else if c == '\'' {
                single = true;
            } else if c == '"' {
                double = true;
            }
            (i, c, quoted || (c == '\'' || c == '"' || c == '\\'))
        })
        .collect()
}

/// `line` without a trailing shell comment (an unquoted `#` at the start of
/// a word).
fn strip_comment(line: &str) -> &str {
    let q = quoting(line);
    for (k, &(i, c, quoted)) in q.iter().enumerate() {
        let word_start = k == 0 || q[k - 1].1.is_whitespace();
        if c == '#' && !quoted && word_start {
            return &line[..i];
        }
    }
    line
}

/// The logical lines of a code block: continuations joined; in a block
/// with `$ ` prompts, only the prompted ones, without the prompt.
fn block_snippets(block: &[(usize, &str)]) -> Vec<Snippet> {
    let prompts = block.iter().any(|(_, l)| l.trim_start().starts_with("$ "));
    let mut out = Vec::new();
    let mut k = 0;
    while k < block.len() {
        let (line, first) = block[k];
        let mut text = String::new();
        let mut cur = first.trim();
        loop {
            match cur.strip_suffix('\\') {
                Some(head) if k + 1 < block.len() => {
                    text.push_str(head.trim_end());
                    text.push(' ');
                    k += 1;
                    cur = block[k].1.trim();
                }
                _ => {
                    text.push_str(cur);
                    break;
                }
            }
        }
        k += 1;
        let text = text.trim();
        let text = match (prompts, text.strip_prefix("$ ")) {
            (_, Some(rest)) => rest,
            (true, None) => continue,
            (false, None) => text,
        };
        let text = strip_comment(text).trim();
        if !text.is_empty() {
            out.push(Snippet {
                line,
                text: text.to_string(),
            });
        }
    }
    out
}

/// The inline code spans of a paragraph (its lines, with their numbers).
fn span_snippets(para: &[(usize, &str)]) -> Vec<Snippet> {
    let Some(&(first_line, _)) = para.first() else {
        return Vec::new();
    };
    let text: String = para.iter().map(|(_, l)| *l).collect::<Vec<_>>().join("\n");
    let bytes = text.as_bytes();
    let run_at = |i: usize| bytes[i..].iter().take_while(|&&b| b == b'`').count();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] != b'`' {
            i += 1;
            continue;
        }
        let n = run_at(i);
        let start = i + n;
        // The closing run: the next run of exactly n backticks.
        let mut j = start;
        let mut close = None;
        while j < bytes.len() {
            if bytes[j] == b'`' {
                let m = run_at(j);
                if m == n {
                    close = Some(j);
                    break;
                }
                j += m;
            } else {
                j += 1;
            }
        }
        match close {
            Some(end) => {
                let line = first_line + text[..i].matches('\n').count();
                let content = text[start..end].replace('\n', " ");
                let content = content.trim();
                if !content.is_empty() {
                    out.push(Snippet {
                        line,
                        text: content.to_string(),
                    });
                }
                i = end + n;
            }
            None => i = start,
        }
    }
    out
}

/// The code-block lines and inline code spans of `md`.
fn snippets(md: &str) -> Vec<Snippet> {
    let lines: Vec<&str> = md.lines().collect();
    let mut out = Vec::new();
    let mut para: Vec<(usize, &str)> = Vec::new();
    let mut k = 0;
    while k < lines.len() {
        let t = lines[k].trim_start();
        if let Some((c, n, info)) = fence_open(t) {
            out.extend(span_snippets(&para));
            para.clear();
            let mut block = Vec::new();
            k += 1;
            while k < lines.len() && !fence_closes(lines[k].trim_start(), c, n) {
                block.push((k + 1, lines[k]));
                k += 1;
            }
            k += 1;
            if is_shell(info) {
                out.extend(block_snippets(&block));
            }
            continue;
        }
        if t.is_empty() {
            out.extend(span_snippets(&para));
            para.clear();
        } else {
            para.push((k + 1, lines[k]));
        }
        k += 1;
    }
    out.extend(span_snippets(&para));
    out
}

/// `text` cut into simple commands: split at unquoted `;`, `&&`, `||`,
/// each ended at an unquoted `|`, `>`, `<` or `&` (with a redirected file
/// descriptor's number).
fn simple_commands(text: &str) -> Vec<String> {
    let q = quoting(text);
    let mut pieces = Vec::new();
    let mut start = 0;
    let mut k = 0;
    while k < q.len() {
        let (i, c, quoted) = q[k];
        let next = q.get(k + 1).map(|x| x.1);
        let two = !quoted && matches!((c, next), ('&', Some('&')) | ('|', Some('|')));
        if two || (!quoted && c == ';') {
            pieces.push(text[start..i].to_string());
            k += if two { 2 } else { 1 };
            start = q.get(k).map_or(text.len(), |x| x.0);
            continue;
        }
        k += 1;
    }
    pieces.push(text[start..].to_string());
    pieces
        .into_iter()
        .map(|p| {
            let q = quoting(&p);
            let end = q
                .iter()
                .find(|&&(_, c, quoted)| !quoted && matches!(c, '|' | '>' | '<' | '&'))
                .map_or(p.len(), |x| x.0);
            let mut head = p[..end].trim_end().to_string();
            // `cmd 2>&1`: the `2` belongs to the redirection.
            if end < p.len()
                && let Some((rest, fd)) = head.rsplit_once(char::is_whitespace)
                && !fd.is_empty()
                && fd.chars().all(|c| c.is_ascii_digit())
            {
                head = rest.trim_end().to_string();
            }
            head.trim().to_string()
        })
        .filter(|p| !p.is_empty())
        .collect()
}

/// Shell variables that the commands of a file set: `NAME=value` as a
/// command of its own, and a `for NAME in FIRST …` loop (its first value).
type Vars = HashMap<String, String>;

/// Notes in `vars` the variable that the simple command `cmd` sets, if any.
fn note_vars(cmd: &str, vars: &mut Vars) {
    let Some(words) = shlex::split(cmd) else {
        return;
    };
    let words: Vec<&str> = words
        .iter()
        .map(String::as_str)
        .skip_while(|w| KEYWORDS.contains(w))
        .collect();
    match words.as_slice() {
        ["for", name, "in", first, ..] => {
            vars.insert(name.to_string(), first.to_string());
        }
        [word] if is_assignment(word) => {
            if let Some((name, value)) = word.split_once('=') {
                vars.insert(name.to_string(), value.to_string());
            }
        }
        _ => {}
    }
}

/// `cmd` with shell variables (`$X`, `${X}`) replaced by their values in
/// `vars`, or by `1` when it has none, and GNU parallel's `{}` by `1`.
fn substitute(cmd: &str, vars: &Vars) -> String {
    let var = Regex::new(r"\$\{([^}]*)\}|\$([A-Za-z_][A-Za-z0-9_]*)").expect("valid regex");
    var.replace_all(cmd, |caps: &regex::Captures<'_>| {
        let name = caps
            .get(1)
            .or_else(|| caps.get(2))
            .map_or("", |m| m.as_str());
        vars.get(name).cloned().unwrap_or_else(|| "1".to_string())
    })
    .replace("{}", "1")
}

/// Shell keywords that may start a simple command of a compound one
/// (`for …; do cpf-tracker …; done`).
const KEYWORDS: [&str; 3] = ["do", "then", "else"];

/// Whether `word` is an environment assignment (`NAME=value`).
fn is_assignment(word: &str) -> bool {
    word.split_once('=').is_some_and(|(name, _)| {
        let mut chars = name.chars();
        chars
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
    })
}

/// Commands that run the command after them.
const WRAPPERS: [&str; 7] = [
    "time",
    "nice",
    "env",
    "nohup",
    "parallel",
    "taskset",
    "/usr/bin/time",
];

/// The arguments after `cargo run`'s `--`, if the options before it run
/// the CLI (and not an example or another package).
fn cargo_run_args(rest: &[String]) -> Option<&[String]> {
    let mut k = 0;
    loop {
        match rest.get(k).map(String::as_str) {
            None => return Some(&[]),
            Some("--") => return Some(&rest[k + 1..]),
            Some("--release" | "-r" | "-q" | "--quiet" | "--locked" | "--offline" | "--frozen") => {
                k += 1;
            }
            Some("-p" | "--package" | "--bin") => {
                if rest.get(k + 1).map(String::as_str) != Some("cpf-tracker") {
                    return None;
                }
                k += 2;
            }
            Some("--package=cpf-tracker" | "--bin=cpf-tracker") => k += 1,
            Some(_) => return None,
        }
    }
}

/// How a command calls the CLI.
#[derive(Debug, Clone, PartialEq)]
struct Invocation {
    /// The arguments, without the program name.
    args: Vec<String>,
    /// Whether the command is just `cpf-tracker` and the arguments (no
    /// wrapper, assignment, path or `cargo run`).
    bare: bool,
}

/// Whether `word` is the installed or a built binary: `cpf-tracker`, or a
/// path to it in a build or `bin` directory (`target/release/cpf-tracker`,
/// `~/.cargo/bin/cpf-tracker`), not the crate's directory.
fn is_program(word: &str) -> bool {
    word == "cpf-tracker"
        || (word.ends_with("/cpf-tracker") && (word.contains("target/") || word.contains("bin/")))
}

/// How the words `words` call the CLI, if they do.
fn cli_args(words: &[String]) -> Option<Invocation> {
    let (mut wrapped, mut parallel) = (false, false);
    let mut k = 0;
    let args: &[String] = loop {
        let w = words.get(k)?;
        if is_assignment(w) || KEYWORDS.contains(&w.as_str()) {
            k += 1;
            continue;
        }
        if is_program(w) {
            break &words[k + 1..];
        }
        if w == "cargo" && words.get(k + 1).is_some_and(|r| r == "run") {
            break cargo_run_args(&words[k + 2..])?;
        }
        if WRAPPERS.contains(&w.as_str()) {
            wrapped = true;
            parallel |= w == "parallel";
        } else if !(wrapped && w.starts_with('-')) {
            return None;
        }
        k += 1;
    };
    let end = if parallel {
        args.iter()
            .position(|a| a.starts_with(":::"))
            .unwrap_or(args.len())
    } else {
        args.len()
    };
    Some(Invocation {
        args: args[..end].to_vec(),
        bare: k == 0 && words[0] == "cpf-tracker",
    })
}

/// Whether `text` mentions the CLI at all.
fn mentions_cli(text: &str) -> bool {
    text.contains("cpf-tracker") || text.contains("cargo run")
}

/// Classifies every simple command of the snippet `text` (including those
/// quoted inside it, see the module docs).
fn classify(text: &str, vars: &mut Vars) -> Vec<Classified> {
    let mut out = Vec::new();
    for cmd in simple_commands(text) {
        note_vars(&cmd, vars);
        let expanded = substitute(&cmd, vars);
        if !mentions_cli(&expanded) {
            continue;
        }
        if cmd.contains('…') || cmd.contains("...") {
            out.push(Classified::Fragment(cmd));
            continue;
        }
        let Some(words) = shlex::split(&expanded) else {
            out.push(Classified::Unsplittable(cmd));
            continue;
        };
        match cli_args(&words) {
            Some(args) => out.push(Classified::Args(cmd, args)),
            None => {
                for w in &words {
                    let w = w.trim();
                    if w.starts_with("cpf-tracker ") || w.starts_with("cargo run ") {
                        out.extend(classify(w, vars));
                    }
                }
            }
        }
    }
    out
}

/// Whether `args` only name a subcommand of the CLI (a reference in prose,
/// such as `cpf-tracker track`): each is a subcommand of the one before.
fn names_subcommand(args: &[String]) -> bool {
    let mut cmd = Cli::command();
    for a in args {
        match cmd.find_subcommand(a) {
            Some(sub) => cmd = sub.clone(),
            None => return false,
        }
    }
    true
}

/// Parses `args` with the CLI: `Ok` when clap accepts them or shows help
/// or the version; otherwise clap's error, on one line.
fn parse(args: &[String]) -> Result<(), String> {
    use clap::error::ErrorKind;
    let argv = std::iter::once("cpf-tracker".to_string()).chain(args.iter().cloned());
    match Cli::try_parse_from(argv) {
        Ok(_) => Ok(()),
        Err(e) if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) => Ok(()),
        Err(e) => {
            let text = e.render().to_string();
            let lines: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.starts_with("Usage:"))
                .filter(|l| !l.is_empty())
                .collect();
            Err(lines.join(" "))
        }
    }
}

/// The outcome of checking the commands of some markdown.
#[derive(Debug, Default)]
struct Report {
    /// Commands parsed.
    parsed: usize,
    /// Fragments and references skipped: `file:line: text`.
    skipped: Vec<String>,
    /// Failures: `file:line: `command`: error`.
    failures: Vec<String>,
}

/// Checks the commands of the markdown `md`, named `file` in the report.
fn check_markdown(file: &str, md: &str, report: &mut Report) {
    let mut vars = Vars::new();
    for s in snippets(md) {
        for c in classify(&s.text, &mut vars) {
            let at = format!("{file}:{}", s.line);
            match c {
                Classified::Fragment(cmd) => report.skipped.push(format!("{at}: {cmd}")),
                Classified::Unsplittable(cmd) => report
                    .failures
                    .push(format!("{at}: `{cmd}`: its quotes do not balance")),
                Classified::Args(_, Invocation { args, .. }) if args.is_empty() => {}
                Classified::Args(cmd, Invocation { args, bare }) => {
                    if bare && names_subcommand(&args) {
                        report
                            .skipped
                            .push(format!("{at}: {cmd} (names a subcommand)"));
                    } else {
                        match parse(&args) {
                            Ok(()) => report.parsed += 1,
                            Err(e) => report.failures.push(format!("{at}: `{cmd}`: {e}")),
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn documented_commands_parse() {
    let root = workspace_root();
    let mut report = Report::default();
    for rel in doc_files(&root) {
        let md = read_doc(&root, &rel);
        check_markdown(&rel.display().to_string(), &md, &mut report);
    }
    eprintln!(
        "{} documented commands parsed; {} skipped:",
        report.parsed,
        report.skipped.len()
    );
    for s in &report.skipped {
        eprintln!("  {s}");
    }
    let mut problems = report.failures.clone();
    if report.parsed < MIN_COMMANDS {
        problems.push(format!(
            "only {} documented commands found, fewer than {MIN_COMMANDS}",
            report.parsed
        ));
    }
    assert!(
        problems.is_empty(),
        "{} documented command(s) do not parse with the CLI:\n{}",
        problems.len(),
        problems.join("\n")
    );
}

#[test]
fn extractor_finds_checks_and_skips_the_right_commands() {
    let md = r#"# Title

Run `cpf-tracker simulate --boxes 3 --out out/s`, then `cpf-tracker
track out/s --out out/t` (the span crosses a line). `cpf-tracker track` names
a subcommand; `track … --seed S` and `cpf-tracker track … --seed S` are
fragments; `cargo build --release` and `crates/cpf-tracker` are not the CLI,
`time cpf-tracker experiment boxes` is.

```sh
# a comment line
cargo run --release -- simulate --boxes 3 \
    --frames 10 --out out/seq   # trailing comment
cpf-tracker track out/seq --no-such-flag --out out/t
cpf-tracker track out/seq --out out/t | tee log.txt 2>&1
RAYON_NUM_THREADS=1 time cpf-tracker experiment boxes --shard ${K}/4 --out out/b
parallel -j4 cpf-tracker experiment boxes --shard {}/4 --out out/b ::: 1 2 3 4
sbatch --array=1-4 --wrap "cpf-tracker experiment boxes --merge --out out/b"
cargo run --release -p kinect-sim --example demo -- --out x.png
cd out && target/release/cpf-tracker --help; cpf-tracker render --kinect
B=target/release/cpf-tracker
for sc in crowded fast; do
  $B simulate --scenario $sc --out out/$sc
done
```

```rust
let s = "cpf-tracker --no-such-flag";
```

```console
$ cpf-tracker --version
cpf-tracker 0.1.0
```
"#;
    let mut report = Report::default();
    check_markdown("t.md", md, &mut report);
    // simulate (span), track (span over two lines), cargo run simulate,
    // track | tee, boxes with a variable, parallel, sbatch --wrap, --help,
    // `$B simulate` in the loop (`--scenario crowded`, not `1`), --version.
    assert_eq!(report.parsed, 10, "{report:#?}");
    // The timed experiment without its --out, the bad flag, with its line,
    // and `render` without its scene and --out.
    assert_eq!(report.failures.len(), 3, "{report:#?}");
    assert!(
        report.failures[0].starts_with("t.md:7: `time cpf-tracker experiment boxes`"),
        "{report:#?}"
    );
    assert!(report.failures[0].contains("--out"), "{report:#?}");
    assert!(
        report.failures[1].starts_with("t.md:13: `cpf-tracker track out/seq --no-such-flag"),
        "{report:#?}"
    );
    assert!(
        report.failures[1].contains("'--no-such-flag'"),
        "{report:#?}"
    );
    assert!(
        report.failures[2].starts_with("t.md:19: `cpf-tracker render --kinect`"),
        "{report:#?}"
    );
    let skipped = report.skipped.join("\n");
    assert!(
        skipped.contains("t.md:4: cpf-tracker track (names a subcommand)"),
        "{skipped}"
    );
    assert!(
        skipped.contains("t.md:5: cpf-tracker track … --seed S"),
        "{skipped}"
    );
    assert_eq!(report.skipped.len(), 2, "{skipped}");

    // The pieces on their own.
    let block = snippets("```\ncargo run --release -- track \\\n  seq --out o # c\n```\n");
    assert_eq!(
        block,
        vec![Snippet {
            line: 2,
            text: "cargo run --release -- track seq --out o".into()
        }]
    );
    assert_eq!(
        simple_commands("a 'x|y' | b; c && d > e 2>&1"),
        ["a 'x|y'", "c", "d"]
    );
    assert_eq!(
        simple_commands("cpf-tracker track s --out o 2>&1 | tee l"),
        ["cpf-tracker track s --out o"]
    );
    assert_eq!(strip_comment("a '#b' c # d"), "a '#b' c ");
    assert_eq!(strip_comment("a#b"), "a#b");
}

/// Patterns of references to the project's internal process: issue
/// numbers, commit hashes, and the wording of its planning, which mean
/// nothing to a reader of the documentation or of `--help`.
fn internal_reference_patterns() -> Vec<(Regex, &'static str)> {
    let re = |p: &str| Regex::new(p).expect("valid regex");
    vec![
        (re(r"(?i)\bissue\s*#?\d+"), "an issue number"),
        (re(r"(?i)\bissue's target"), "an issue's target"),
        (re(r"(?:^|[^\w&/#])(#\d+)\b"), "an issue reference"),
        (re(r"`[0-9a-f]{7,40}`"), "a commit hash"),
        (re(r"(?i)\bnumpy prototype"), "process wording"),
        (re(r"(?i)\bbefore this work\b"), "process wording"),
        (re(r"(?i)\bthis round\b"), "process wording"),
        (re(r"(?i)\bthe lead\b"), "process wording"),
        (re(r"(?i)\bhas not landed\b"), "process wording"),
        (re(r"(?i)\bload average\b"), "process wording"),
    ]
}

/// The internal references in `text` (named `name`): `name:line: match
/// (what it is)`; a pattern's first group, where it has one, is the match.
/// A backticked hex string is a commit hash only if it has both a digit
/// and a letter.
fn internal_references(name: &str, text: &str) -> Vec<String> {
    let patterns = internal_reference_patterns();
    let mut hits = Vec::new();
    for (k, line) in text.lines().enumerate() {
        for (re, what) in &patterns {
            for caps in re.captures_iter(line) {
                let Some(m) = caps.get(1).or_else(|| caps.get(0)) else {
                    continue;
                };
                let s = m.as_str();
                if *what == "a commit hash"
                    && !(s.chars().any(|c| c.is_ascii_digit())
                        && s.chars().any(|c| c.is_ascii_alphabetic()))
                {
                    continue;
                }
                hits.push(format!("{name}:{}: {s} ({what})", k + 1));
            }
        }
    }
    hits
}

/// The long `--help` of the CLI and of every subcommand, as printed: `(the
/// command line that shows it, the text)`.
fn all_help() -> Vec<(String, String)> {
    fn walk(cmd: &clap::Command, path: &mut Vec<String>, out: &mut Vec<(String, String)>) {
        let argv = path.iter().cloned().chain(["--help".to_string()]);
        let text = match Cli::command().try_get_matches_from(argv) {
            Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelp => e.render().to_string(),
            other => panic!("`{} --help` shows no help: {other:?}", path.join(" ")),
        };
        out.push((format!("{} --help", path.join(" ")), text));
        for sub in cmd.get_subcommands() {
            if sub.get_name() == "help" {
                continue;
            }
            path.push(sub.get_name().to_string());
            walk(sub, path, out);
            path.pop();
        }
    }
    let mut cmd = Cli::command();
    cmd.build();
    let mut out = Vec::new();
    walk(&cmd, &mut vec!["cpf-tracker".to_string()], &mut out);
    out
}

/// The internal references in every subcommand's long `--help`.
fn help_references() -> Vec<String> {
    all_help()
        .iter()
        .flat_map(|(name, text)| internal_references(name, text))
        .collect()
}

#[test]
fn help_has_no_internal_references() {
    let help = all_help();
    assert!(help.len() > 10, "only {} help texts", help.len());
    let hits = help_references();
    assert!(
        hits.is_empty(),
        "internal references in --help:\n{}",
        hits.join("\n")
    );
}

#[test]
fn no_internal_references() {
    let root = workspace_root();
    let mut hits = Vec::new();
    for rel in doc_files(&root) {
        let md = read_doc(&root, &rel);
        hits.extend(internal_references(&rel.display().to_string(), &md));
    }
    hits.extend(help_references());
    assert!(
        hits.is_empty(),
        "{} internal reference(s) in the documentation or --help:\n{}",
        hits.len(),
        hits.join("\n")
    );
}

#[test]
fn internal_reference_patterns_catch_what_they_should() {
    let text = "Issue 12: arms\n(see issue #4) and #12, commit `3cd8de2`\n\
                the issue's target; this round; the lead said\n\
                fine: `deadbeef`, `1234567`, `#12` in `&#12;`, issues, roundtrip,\n\
                the leading term, C# 7, a#1b, page/#3\n";
    let hits = internal_references("t", text);
    let found: Vec<&str> = hits.iter().map(String::as_str).collect();
    assert_eq!(
        found,
        [
            "t:1: Issue 12 (an issue number)",
            "t:2: issue #4 (an issue number)",
            "t:2: #4 (an issue reference)",
            "t:2: #12 (an issue reference)",
            "t:2: `3cd8de2` (a commit hash)",
            "t:3: issue's target (an issue's target)",
            "t:3: this round (process wording)",
            "t:3: the lead (process wording)",
            "t:4: #12 (an issue reference)",
        ]
    );
}
