//! The resumable result store the experiments share: an output directory
//! holding `params.ron` (the parameter record), the experiment's work
//! directories (its "leftovers": `cells/`, `sequences/`, `runs/`) and its
//! summary files.
//!
//! A run checks `params.ron` against the requested parameters
//! ([`Store::recorded`]): the first field that differs is a
//! [`StoreError::Mismatch`], an unreadable record a [`StoreError::Params`],
//! and work directories without a record a [`StoreError::BadFile`]. With
//! `--force` those three start the run over ([`StoreError::starts_over`],
//! [`Store::remove_leftovers`], [`Store::remove_outputs`]). The record is
//! written atomically ([`Store::write_params`]), so several shards may
//! prepare one store at the same time.

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

/// The name of the parameter record inside the output directory.
pub const PARAMS_FILE: &str = "params.ron";

/// What can go wrong with a store (and with its files).
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The output directory holds a run with different parameters.
    #[error(
        "{field}: {path} was made with {field} = {recorded}, not {requested} (use --force to start over, or another --out)"
    )]
    Mismatch {
        /// The field (flag) that differs.
        field: &'static str,
        /// The `params.ron` file.
        path: PathBuf,
        /// The recorded value.
        recorded: String,
        /// The requested value.
        requested: String,
    },
    /// A path of the output directory is not what the experiment writes.
    #[error("{}: {message}", path.display())]
    BadFile {
        /// The file or directory.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A `params.ron` that is not a parameter record of the experiment.
    #[error(
        "{}: not a parameter record of `experiment {experiment}` ({source}); use --force to start over, or another --out",
        path.display()
    )]
    Params {
        /// The `params.ron` file.
        path: PathBuf,
        /// The experiment's subcommand, e.g. `boxes`.
        experiment: &'static str,
        /// The parser's error (boxed: it is large).
        #[source]
        source: Box<ron::error::SpannedError>,
    },
    /// The parameters could not be serialised to RON.
    #[error("{}: cannot serialise the parameters: {source}", path.display())]
    Serialise {
        /// The `params.ron` file.
        path: PathBuf,
        /// The serialiser's error.
        #[source]
        source: ron::Error,
    },
    /// A cell file under `cells/` that cannot be read back (or written).
    #[error("{}: {reason} (delete it to recompute the cell)", path.display())]
    Cell {
        /// The cell file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
        /// The CSV reader's error, where there is one.
        #[source]
        source: Option<csv::Error>,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl StoreError {
    /// Whether `--force` deletes the store and starts over on this error
    /// (other parameters, an unreadable record, or an unrecorded store).
    pub fn starts_over(&self) -> bool {
        matches!(
            self,
            StoreError::Mismatch { .. } | StoreError::Params { .. } | StoreError::BadFile { .. }
        )
    }
}

/// A closure turning an I/O error on `path` into [`StoreError::Io`].
pub fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` atomically ([`depth_render::atomic`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    depth_render::atomic::write_atomic(path, bytes).map_err(io_err(path))
}

/// Removes the file `path` if it exists.
pub fn remove_file(path: &Path) -> Result<(), StoreError> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io_err(path)(e)),
    }
}

/// Removes the directory `path` and everything in it, if it exists.
pub fn remove_dir(path: &Path) -> Result<(), StoreError> {
    match std::fs::remove_dir_all(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io_err(path)(e)),
    }
}

/// A parameter record (the on-disk form of an experiment's configuration).
pub trait Record: Serialize + DeserializeOwned {
    /// Every field compared between a recorded and a requested run, in
    /// order: its name (the CLI flag) and its value as the error shows it.
    fn fields(&self) -> Vec<(&'static str, String)>;

    /// The first field that differs from `want`: (name, recorded,
    /// requested).
    fn first_difference(&self, want: &Self) -> Option<(&'static str, String, String)> {
        self.fields()
            .into_iter()
            .zip(want.fields())
            .find(|((_, a), (_, b))| a != b)
            .map(|((field, a), (_, b))| (field, a, b))
    }
}

/// Joins the values of a list field with commas, as the errors show it.
/// A CSV reader over a cell file's `bytes` (read from `path`) whose first
/// line must be `header`; the error names the file and the header.
pub fn cell_reader<'a>(
    path: &Path,
    bytes: &'a [u8],
    header: &str,
) -> Result<csv::Reader<&'a [u8]>, StoreError> {
    let mut reader = csv::Reader::from_reader(bytes);
    let header_ok = reader
        .headers()
        .is_ok_and(|h| h.iter().eq(header.split(',')));
    if !header_ok {
        return Err(StoreError::Cell {
            path: path.to_path_buf(),
            reason: format!("the first line is not the header {header}"),
            source: None,
        });
    }
    Ok(reader)
}

/// The first item of `items` that an earlier one equals (the check behind
/// every experiment's "is listed twice").
pub fn first_duplicate<T: PartialEq>(items: &[T]) -> Option<&T> {
    items
        .iter()
        .enumerate()
        .find(|(i, x)| items[..*i].contains(x))
        .map(|(_, x)| x)
}

pub fn list<T: std::fmt::Display>(v: &[T]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// One experiment's output directory.
#[derive(Debug, Clone, Copy)]
pub struct Store<'a> {
    /// The output directory.
    pub dir: &'a Path,
    /// The experiment's subcommand, named when `params.ron` is not its
    /// record (e.g. `boxes`).
    pub experiment: &'static str,
    /// The work directories a run leaves (relative to `dir`, checked in
    /// order): without `params.ron` they make the parameters unknown.
    pub leftovers: &'a [&'a str],
    /// The summary files (relative to `dir`).
    pub outputs: &'a [&'a str],
}

impl Store<'_> {
    /// The path of `params.ron`.
    pub fn params_path(&self) -> PathBuf {
        self.dir.join(PARAMS_FILE)
    }

    /// Reads `params.ron` and compares it with `want`: `Ok(None)` when the
    /// directory holds no store (no `params.ron`, no leftover), `Ok(Some(text))`
    /// (the file's text) when it records `want`, and otherwise the error a
    /// run without `--force` reports: the first field that differs, an
    /// unreadable record, or leftovers of an unrecorded run.
    pub fn recorded<R: Record>(&self, want: &R) -> Result<Option<String>, StoreError> {
        let path = self.params_path();
        let mut read_again = true;
        loop {
            match std::fs::read_to_string(&path) {
                Ok(text) => {
                    let have = ron::from_str::<R>(&text).map_err(|e| StoreError::Params {
                        path: path.clone(),
                        experiment: self.experiment,
                        source: Box::new(e),
                    })?;
                    if let Some((field, recorded, requested)) = have.first_difference(want) {
                        return Err(StoreError::Mismatch {
                            field,
                            path,
                            recorded,
                            requested,
                        });
                    }
                    return Ok(Some(text));
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    let leftover = self
                        .leftovers
                        .iter()
                        .map(|l| self.dir.join(l))
                        .find(|p| p.exists());
                    match leftover {
                        None => return Ok(None),
                        // A shard starting at the same time writes params.ron
                        // before it creates its work directories: read it
                        // again once.
                        Some(_) if read_again => read_again = false,
                        Some(p) => {
                            return Err(StoreError::BadFile {
                                path: p,
                                message: format!(
                                    "exists but {PARAMS_FILE} does not, so its parameters are unknown; use --force to start over, or another --out"
                                ),
                            });
                        }
                    }
                }
                Err(e) => return Err(io_err(&path)(e)),
            }
        }
    }

    /// Deletes the work directories ([`Store::leftovers`]).
    pub fn remove_leftovers(&self) -> Result<(), StoreError> {
        for l in self.leftovers {
            remove_dir(&self.dir.join(l))?;
        }
        Ok(())
    }

    /// Deletes the summary files ([`Store::outputs`]).
    pub fn remove_outputs(&self) -> Result<(), StoreError> {
        for name in self.outputs {
            remove_file(&self.dir.join(name))?;
        }
        Ok(())
    }

    /// Writes `want` to `params.ron` (atomically) unless `recorded`, the
    /// file's text, already is exactly that.
    pub fn write_params<R: Record>(
        &self,
        want: &R,
        recorded: Option<&str>,
    ) -> Result<(), StoreError> {
        let path = self.params_path();
        let text =
            ron::ser::to_string_pretty(want, ron::ser::PrettyConfig::new()).map_err(|source| {
                StoreError::Serialise {
                    path: path.clone(),
                    source,
                }
            })?;
        if recorded != Some(text.as_str()) {
            write_atomic(&path, text.as_bytes())?;
        }
        Ok(())
    }

    /// Creates the directory, checks `params.ron` against `want` and writes
    /// it if missing or different. Without `force`, a recorded run with
    /// other parameters, an unreadable record or leftovers without a record
    /// are an error ([`Store::recorded`]); with `force`, the leftovers and
    /// the summaries are deleted and the run starts over. Safe for several
    /// shards at once (same parameters): a reader sees the old or the new
    /// record, both whole.
    pub fn prepare<R: Record>(&self, want: &R, force: bool) -> Result<(), StoreError> {
        std::fs::create_dir_all(self.dir).map_err(io_err(self.dir))?;
        let recorded = match self.recorded(want) {
            Ok(r) => r,
            Err(e) if force && e.starts_over() => {
                self.remove_leftovers()?;
                self.remove_outputs()?;
                None
            }
            Err(e) => return Err(e),
        };
        self.write_params(want, recorded.as_deref())
    }
}

/// Defaults of the model fields added to `params.ron` records after the
/// first stores were written: the settings those stores were made with,
/// spelled out, so they do not follow later changes of the tracker's
/// defaults.
pub mod legacy {
    /// The process model before `--process` existed.
    pub fn process() -> String {
        "damped".into()
    }

    /// The noise scale before `--noise-scale` existed.
    pub fn noise_scale() -> f64 {
        1.0
    }

    /// p(occluded | visible) before `--p-occlude` existed.
    pub fn p_occlude() -> f64 {
        0.1
    }

    /// p(occluded | occluded) before `--p-stay-occluded` existed.
    pub fn p_stay_occluded() -> f64 {
        0.7
    }
}
