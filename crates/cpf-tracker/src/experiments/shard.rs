//! Spreading an experiment's cells over many processes (`--shard K/N`) and
//! assembling their results (`--merge`), shared by the experiments that keep
//! a resumable cell store (`OUT/params.ron`, `OUT/cells/`).
//!
//! An experiment numbers its cells in its documented grid order, from 0.
//! Shard `K/N` owns cell `i` exactly when `i mod N = K − 1` ([`Shard::owns`]):
//! a round-robin split, so that every shard gets a mix of cheap and costly
//! cells, and the `N` shards together own every cell exactly once.
//!
//! Shards of one store may run at the same time, on one machine or on
//! several sharing a file system: every file they write goes through
//! [`depth_render::atomic::write_atomic`] (temporary file, then rename), and
//! every directory that several of them may need (a simulated sequence) is
//! built in a temporary directory beside its final place and renamed into
//! place ([`build_dir_atomically`]), so that a reader sees it complete or not
//! at all.
//!
//! An experiment adopts this with a [`Mode`] (from its flags with
//! [`Mode::from_flags`]): compute the cells [`Mode::computes`], and write the
//! summary only when [`Mode::summarises`].

use std::fmt;
use std::path::Path;
use std::str::FromStr;

/// What is wrong with `--shard`, `--merge` or their combination with
/// `--force`. The message starts with the flag it is about (without the
/// dashes), as the experiments' other flag errors do.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// Not of the form `K/N` with whole numbers.
    #[error("shard: expected K/N with whole numbers 1 <= K <= N (e.g. 3/16), got {0:?}")]
    Syntax(String),
    /// `K` outside `1..=N` (or `N = 0`).
    #[error("shard: {k}/{n}: K must be between 1 and N, and N at least 1")]
    Range {
        /// The requested shard.
        k: usize,
        /// The requested shard count.
        n: usize,
    },
    /// `--shard` together with `--merge`.
    #[error("shard: cannot be combined with --merge (the merge reads every shard's cells)")]
    WithMerge,
    /// `--shard` together with `--force`.
    #[error(
        "shard: cannot be combined with --force: another shard may be using the store (start over with a plain --force run, or use another --out)"
    )]
    WithForce,
    /// `--merge` together with `--force`.
    #[error(
        "merge: cannot be combined with --force (it computes nothing, and --force would delete the cells it merges)"
    )]
    MergeWithForce,
}

/// Shard `K` of `N` (1 ≤ K ≤ N), written `K/N`; see the module docs for
/// which cells it owns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Shard {
    index: usize,
    count: usize,
}

impl Shard {
    /// Shard `k` of `n`; an error unless 1 ≤ k ≤ n.
    pub fn new(k: usize, n: usize) -> Result<Shard, ShardError> {
        if n == 0 || k == 0 || k > n {
            return Err(ShardError::Range { k, n });
        }
        Ok(Shard { index: k, count: n })
    }

    /// `K`, from 1.
    pub fn index(self) -> usize {
        self.index
    }

    /// `N`.
    pub fn count(self) -> usize {
        self.count
    }

    /// Whether this shard computes cell `cell` (0-based, in the
    /// experiment's grid order): `cell mod N = K − 1`.
    pub fn owns(self, cell: usize) -> bool {
        cell % self.count == self.index - 1
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = ShardError;

    /// Parses `K/N` (surrounding spaces allowed, signs not).
    fn from_str(s: &str) -> Result<Shard, ShardError> {
        let syntax = || ShardError::Syntax(s.to_string());
        let (k, n) = s.trim().split_once('/').ok_or_else(syntax)?;
        let number = |t: &str| -> Result<usize, ShardError> {
            let t = t.trim();
            if t.is_empty() || !t.bytes().all(|b| b.is_ascii_digit()) {
                return Err(syntax());
            }
            t.parse().map_err(|_| syntax())
        };
        Shard::new(number(k)?, number(n)?)
    }
}

/// What one run of an experiment does with its cell store.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Compute every missing cell, then write the summary (the plain run).
    #[default]
    All,
    /// Compute only the missing cells this shard owns; write no summary.
    Shard(Shard),
    /// Compute nothing: write the summary from the cells present, which must
    /// be every cell of the grid.
    Merge,
}

impl Mode {
    /// The mode the flags ask for: `shard` is the `--shard` value, if given.
    /// `--force` is refused with `--shard` (another shard may be using the
    /// store) and with `--merge`.
    pub fn from_flags(shard: Option<&str>, merge: bool, force: bool) -> Result<Mode, ShardError> {
        match (shard, merge) {
            (Some(s), merge) => {
                let shard: Shard = s.parse()?;
                if merge {
                    Err(ShardError::WithMerge)
                } else if force {
                    Err(ShardError::WithForce)
                } else {
                    Ok(Mode::Shard(shard))
                }
            }
            (None, true) if force => Err(ShardError::MergeWithForce),
            (None, true) => Ok(Mode::Merge),
            (None, false) => Ok(Mode::All),
        }
    }

    /// Checks that `force` may go with this mode (see [`Mode::from_flags`]).
    pub fn check_force(self, force: bool) -> Result<(), ShardError> {
        match (self, force) {
            (Mode::Shard(_), true) => Err(ShardError::WithForce),
            (Mode::Merge, true) => Err(ShardError::MergeWithForce),
            _ => Ok(()),
        }
    }

    /// Whether this run computes cell `cell` when it is missing.
    pub fn computes(self, cell: usize) -> bool {
        match self {
            Mode::All => true,
            Mode::Shard(s) => s.owns(cell),
            Mode::Merge => false,
        }
    }

    /// Whether this run writes the summary (every mode but a shard's).
    pub fn summarises(self) -> bool {
        !matches!(self, Mode::Shard(_))
    }
}

/// How [`build_dir_atomically`] came by its directory.
#[derive(Debug)]
pub enum Published<T> {
    /// This call built it and renamed it into place.
    Built(T),
    /// It was already in place (finished earlier, or by another process
    /// that won the race); this call's copy, if any, was dropped.
    Found(T),
}

impl<T> Published<T> {
    /// The loaded directory, however it came.
    pub fn into_inner(self) -> T {
        match self {
            Published::Built(t) | Published::Found(t) => t,
        }
    }
}

/// Makes sure the directory `dest` holds a finished result, safely when
/// several processes try at once, and returns it loaded.
///
/// `load` reads a finished directory (`None`: absent, unfinished or not
/// this result). When `dest` already loads, that is returned. Otherwise
/// `build` fills a fresh temporary directory beside `dest` (same parent,
/// named `.NAME.XXXXXX.part`), which is then renamed to `dest`: a reader
/// never sees `dest` half-written. If another process got there first,
/// this call's copy is deleted and theirs used. A `dest` that exists but
/// does not load (left by an interrupted run of an older version, which
/// wrote in place) is moved aside and deleted before the rename. On an error
/// of `build` the temporary directory is deleted; `io_err` turns I/O errors
/// (with the path concerned) into the caller's error type.
pub fn build_dir_atomically<T, E>(
    dest: &Path,
    load: impl Fn(&Path) -> Option<T>,
    build: impl FnOnce(&Path) -> Result<(), E>,
    io_err: impl Fn(&Path, std::io::Error) -> E,
) -> Result<Published<T>, E> {
    if let Some(t) = load(dest) {
        return Ok(Published::Found(t));
    }
    let parent = match dest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    std::fs::create_dir_all(parent).map_err(|e| io_err(parent, e))?;
    let prefix = format!(".{name}.");
    let temp_dir = |suffix: &str| {
        let mut b = tempfile::Builder::new();
        b.prefix(&prefix).suffix(suffix);
        #[cfg(unix)]
        {
            // What `create_dir` would give (the umask applies), not
            // tempfile's private 0700: results are for other users to read.
            use std::os::unix::fs::PermissionsExt;
            b.permissions(std::fs::Permissions::from_mode(0o777));
        }
        b.tempdir_in(parent).map_err(|e| io_err(parent, e))
    };
    let tmp = temp_dir(".part")?;
    build(tmp.path())?;
    let mut last_error = None;
    for _ in 0..3 {
        match std::fs::rename(tmp.path(), dest) {
            Ok(()) => {
                let _ = tmp.keep();
                return match load(dest) {
                    Some(t) => Ok(Published::Built(t)),
                    None => Err(io_err(
                        dest,
                        std::io::Error::new(
                            std::io::ErrorKind::InvalidData,
                            "was renamed into place but cannot be loaded back",
                        ),
                    )),
                };
            }
            Err(e) => {
                // Another process won the race: use theirs (ours is dropped).
                if let Some(t) = load(dest) {
                    return Ok(Published::Found(t));
                }
                if dest.exists() {
                    // A stale leftover: move it aside (atomically, so a
                    // racing process sees it or not), delete it, retry.
                    let trash = temp_dir(".stale")?;
                    match std::fs::rename(dest, trash.path().join(&name)) {
                        Ok(()) => {}
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                        Err(e) => return Err(io_err(dest, e)),
                    }
                }
                last_error = Some(e);
            }
        }
    }
    Err(io_err(
        dest,
        last_error.unwrap_or_else(|| std::io::Error::other("could not be renamed into place")),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_k_of_n_and_refuses_the_rest() {
        let s: Shard = "3/16".parse().unwrap();
        assert_eq!((s.index(), s.count()), (3, 16));
        assert_eq!(s.to_string(), "3/16");
        assert_eq!(" 1/1 ".parse::<Shard>().unwrap(), Shard::new(1, 1).unwrap());
        for bad in [
            "x", "", "3", "/3", "3/", "1/2/3", "+1/2", "-1/2", "1.0/2", "a/b",
        ] {
            assert_eq!(
                bad.parse::<Shard>(),
                Err(ShardError::Syntax(bad.to_string())),
                "{bad:?}"
            );
        }
        for (bad, k, n) in [("0/3", 0, 3), ("4/3", 4, 3), ("0/0", 0, 0), ("1/0", 1, 0)] {
            assert_eq!(
                bad.parse::<Shard>(),
                Err(ShardError::Range { k, n }),
                "{bad}"
            );
        }
        // Too large for usize: a syntax error, not a panic.
        assert!(matches!(
            "1/99999999999999999999999".parse::<Shard>(),
            Err(ShardError::Syntax(_))
        ));
        for e in [
            "x".parse::<Shard>().unwrap_err(),
            "4/3".parse::<Shard>().unwrap_err(),
            ShardError::WithMerge,
            ShardError::WithForce,
        ] {
            assert!(e.to_string().starts_with("shard: "), "{e}");
        }
        assert!(
            ShardError::MergeWithForce
                .to_string()
                .starts_with("merge: ")
        );
    }

    #[test]
    fn every_cell_has_exactly_one_owner() {
        for n in 1..=7 {
            let shards: Vec<Shard> = (1..=n).map(|k| Shard::new(k, n).unwrap()).collect();
            let mut per_shard = vec![0usize; n];
            for cell in 0..50 {
                let owners: Vec<usize> = shards
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.owns(cell))
                    .map(|(i, _)| i)
                    .collect();
                assert_eq!(owners.len(), 1, "cell {cell} of {n} shards: {owners:?}");
                assert_eq!(owners[0], cell % n);
                per_shard[owners[0]] += 1;
            }
            // Balanced: shares differ by at most one cell.
            let (lo, hi) = (per_shard.iter().min(), per_shard.iter().max());
            assert!(hi.unwrap() - lo.unwrap() <= 1, "{per_shard:?}");
        }
    }

    #[test]
    fn modes_from_flags() {
        assert_eq!(Mode::from_flags(None, false, false), Ok(Mode::All));
        assert_eq!(Mode::from_flags(None, false, true), Ok(Mode::All));
        assert_eq!(Mode::from_flags(None, true, false), Ok(Mode::Merge));
        let two = Shard::new(2, 4).unwrap();
        assert_eq!(
            Mode::from_flags(Some("2/4"), false, false),
            Ok(Mode::Shard(two))
        );
        assert_eq!(
            Mode::from_flags(Some("2/4"), true, false),
            Err(ShardError::WithMerge)
        );
        assert_eq!(
            Mode::from_flags(Some("2/4"), false, true),
            Err(ShardError::WithForce)
        );
        assert_eq!(
            Mode::from_flags(None, true, true),
            Err(ShardError::MergeWithForce)
        );
        // A bad value is reported before the combination.
        assert!(matches!(
            Mode::from_flags(Some("0/4"), true, true),
            Err(ShardError::Range { .. })
        ));
        assert!(Mode::Shard(two).check_force(true).is_err());
        assert!(Mode::All.check_force(true).is_ok());
        assert!(Mode::All.computes(5) && !Mode::Merge.computes(5));
        assert!(Mode::Shard(two).computes(5) && !Mode::Shard(two).computes(4));
        assert!(Mode::All.summarises() && Mode::Merge.summarises());
        assert!(!Mode::Shard(two).summarises());
    }

    fn load(dir: &Path) -> Option<String> {
        std::fs::read_to_string(dir.join("done")).ok()
    }

    fn build(dir: &Path, tag: &str) -> std::io::Result<()> {
        for i in 0..20 {
            std::fs::write(dir.join(format!("part{i}")), tag)?;
        }
        std::fs::write(dir.join("done"), "finished")
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn concurrent_builders_publish_one_complete_directory() {
        let root = tempfile::tempdir().unwrap();
        let dest = root.path().join("seqs").join("3boxes");
        let results: Vec<Published<String>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|t| {
                    let dest = &dest;
                    s.spawn(move || {
                        build_dir_atomically(
                            dest,
                            load,
                            |d| {
                                // Every reader of `dest` sees it finished.
                                if let Ok(entries) = std::fs::read_dir(dest) {
                                    assert_eq!(entries.count(), 21);
                                }
                                build(d, &format!("thread {t}"))
                            },
                            |_, e| e,
                        )
                        .unwrap()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let built = results
            .iter()
            .filter(|r| matches!(r, Published::Built(_)))
            .count();
        assert!(built >= 1, "someone built it");
        for r in results {
            assert_eq!(r.into_inner(), "finished");
        }
        // One writer's files, all of them; no temporary directory left.
        assert_eq!(names(&dest).len(), 21);
        let tags: std::collections::HashSet<String> = (0..20)
            .map(|i| std::fs::read_to_string(dest.join(format!("part{i}"))).unwrap())
            .collect();
        assert_eq!(tags.len(), 1, "{tags:?}");
        assert_eq!(names(dest.parent().unwrap()), ["3boxes"]);
        // Already there: found, nothing built.
        let again = build_dir_atomically(
            &dest,
            load,
            |_| -> std::io::Result<()> { panic!("must not build") },
            |_, e| e,
        )
        .unwrap();
        assert!(matches!(again, Published::Found(_)));
    }

    #[test]
    fn a_failed_build_leaves_nothing_and_a_stale_directory_is_replaced() {
        let root = tempfile::tempdir().unwrap();
        let dest = root.path().join("1boxes");
        let r = build_dir_atomically(
            &dest,
            load,
            |d| {
                std::fs::write(d.join("part0"), "x")?;
                Err(std::io::Error::other("simulated failure"))
            },
            |_, e| e,
        );
        assert_eq!(r.unwrap_err().to_string(), "simulated failure");
        assert!(names(root.path()).is_empty(), "{:?}", names(root.path()));
        // A half-written directory of an older, in-place writer.
        std::fs::create_dir(&dest).unwrap();
        std::fs::write(dest.join("part0"), "old").unwrap();
        let r = build_dir_atomically(&dest, load, |d| build(d, "new"), |_, e| e).unwrap();
        assert!(matches!(r, Published::Built(_)));
        assert_eq!(std::fs::read_to_string(dest.join("part0")).unwrap(), "new");
        assert_eq!(names(root.path()), ["1boxes"]);
    }
}
