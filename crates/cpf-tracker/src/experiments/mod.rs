//! The paper's experiments as a library: each study implements
//! [`Experiment`] (its parameter record, its cells, how one cell is computed
//! and stored, and its summary), and the one driver [`run`] does what every
//! study shares: the store and `--force` ([`store`]), resuming finished
//! cells, `--shard K/N` and `--merge` ([`shard`]), and the summary written
//! only when every cell is there.
//!
//! The output rows the studies write (cells and summary CSVs) are defined
//! once in [`crate::rows`].

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

use indicatif::ProgressBar;
use rayon::prelude::*;

use crate::experiments::shard::{Mode, ShardError};
use crate::experiments::store::{Record, Store, StoreError};

pub mod ablation;
pub mod arm;
pub mod block_order;
pub mod boxes;
pub mod consistency;
pub mod linear_gaussian;
pub mod shard;
pub mod store;

/// A merge (or a run whose cells vanished while it ran) found cells
/// missing: nothing was written. The one "N of the M cells are missing"
/// error of every experiment.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "merge: {missing} of {total} {unit} are missing from {} (first: {first}); finish the shards that compute them, or rerun without --merge to compute them here",
    cells.display()
)]
pub struct Incomplete {
    /// The directory of the cell files (e.g. `cells/`).
    pub cells: PathBuf,
    /// Cells missing.
    pub missing: usize,
    /// Cells in the grid.
    pub total: usize,
    /// The file name of the first missing cell, in grid order.
    pub first: String,
    /// What the experiment calls its cells ([`Experiment::UNIT`]).
    pub unit: &'static str,
}

/// One study: its parameters, its grid of cells, how one cell is computed,
/// stored and read back, and its summary. [`run`] drives it.
///
/// The cells are numbered in the order [`Experiment::cells`] lists them
/// (the study's documented grid order), which decides the shard that owns
/// each. Every method takes `&self`: an input several cells share (a
/// simulated sequence) is built lazily behind a [`Shared`] slot, so that
/// cells may also be computed in parallel ([`Experiment::PARALLEL`]).
pub trait Experiment: Sync {
    /// The on-disk parameter record (`params.ron`).
    type Params: Record;
    /// What names one cell (e.g. box count, filter and run).
    type Key: Sync;
    /// The result of one cell.
    type Cell: Send;
    /// What the summary step returns (at least the files it wrote).
    type Summary;
    /// The study's error; the driver's own errors convert into it.
    type Error: From<StoreError> + From<ShardError> + From<Incomplete> + Send;

    /// What the cells are called in [`Incomplete`] (`cells`, `runs`, …).
    const UNIT: &'static str = "cells";
    /// Whether the missing cells may be computed in parallel (rayon).
    const PARALLEL: bool = false;
    /// Whether a computed cell is replaced by what its file reads back (so
    /// that a fresh run summarises exactly the numbers a resumed one does).
    const READ_BACK: bool = true;

    /// The store in `out`: the subcommand, the work directories and the
    /// summary files.
    fn store<'a>(&'a self, out: &'a Path) -> Store<'a>;

    /// The parameter record of this configuration.
    fn params(&self) -> Self::Params;

    /// Every cell, in grid order.
    fn cells(&self) -> Vec<Self::Key>;

    /// The directory of the cell files, named when cells are missing.
    fn cells_dir(&self, out: &Path) -> PathBuf {
        out.join("cells")
    }

    /// The file of one cell (a finished cell exists, since every file is
    /// written atomically).
    fn cell_path(&self, out: &Path, key: &Self::Key) -> PathBuf;

    /// Reads a cell back from its file's contents `bytes` (read from
    /// `path`), checking that it is the cell `key`.
    fn decode(&self, path: &Path, bytes: &[u8], key: &Self::Key)
    -> Result<Self::Cell, Self::Error>;

    /// The contents of the file of the cell `key` (to be written to `path`).
    fn encode(
        &self,
        path: &Path,
        key: &Self::Key,
        cell: &Self::Cell,
    ) -> Result<Vec<u8>, Self::Error>;

    /// Computes one cell (of the store in `out`), counting its work on
    /// `progress`.
    fn compute(
        &self,
        out: &Path,
        key: &Self::Key,
        progress: &ProgressBar,
    ) -> Result<Self::Cell, Self::Error>;

    /// Writes the summary files into `out` from every cell, in grid order.
    fn summarise(&self, out: &Path, cells: &[Self::Cell]) -> Result<Self::Summary, Self::Error>;

    /// Prepares the store for a run in `mode`: a merge only checks the
    /// record (it writes nothing but the summaries); the other modes check
    /// it, start over with `force` ([`Store::prepare`]) and create
    /// [`Experiment::cells_dir`].
    fn prepare(&self, out: &Path, mode: Mode, force: bool) -> Result<(), Self::Error> {
        prepare_store(
            &self.store(out),
            &self.params(),
            &self.cells_dir(out),
            mode,
            force,
        )?;
        Ok(())
    }

    /// Sets up `progress` for the cells this run computes (`todo`, in the
    /// order they will be computed): by default one step per cell.
    fn plan(&self, todo: &[&Self::Key], progress: &ProgressBar) {
        progress.set_length(todo.len() as u64);
        progress.set_position(0);
    }

    /// Reorders `todo` (indices into [`Experiment::cells`]) for computing;
    /// the results do not depend on the order. By default grid order.
    fn schedule(&self, _keys: &[Self::Key], _todo: &mut [usize], _mode: Mode) {}
}

/// The store preparation of [`Experiment::prepare`]: with [`Mode::Merge`]
/// only [`Store::recorded`]; otherwise [`Store::prepare`], then `cells`
/// is created.
pub fn prepare_store<R: Record>(
    store: &Store<'_>,
    params: &R,
    cells: &Path,
    mode: Mode,
    force: bool,
) -> Result<(), StoreError> {
    if mode == Mode::Merge {
        store.recorded(params)?;
        return Ok(());
    }
    store.prepare(params, force)?;
    std::fs::create_dir_all(cells).map_err(store::io_err(cells))
}

/// What [`run`] did.
#[derive(Debug, Clone)]
pub struct Outcome<C, S> {
    /// The cells in grid order: every cell, or for a shard the cells it
    /// owns.
    pub cells: Vec<C>,
    /// Cells computed in this call.
    pub computed: usize,
    /// Cells read back from their files (finished by an earlier call).
    pub skipped: usize,
    /// Missing cells left to the other shards (0 unless a shard).
    pub left_to_others: usize,
    /// What [`Experiment::summarise`] returned (`None` for a shard).
    pub summary: Option<S>,
}

/// Runs `exp` into `out` as `mode` asks: prepares the store (`force`
/// starts over, and is refused with a shard and with a merge), reads back
/// every finished cell, computes the missing ones `mode` asks for
/// ([`Mode::computes`]) and writes each atomically, then, unless a shard,
/// summarises. A merge computes nothing and fails with [`Incomplete`],
/// writing nothing, when some cell is missing; a shard reads back only the
/// cells it owns.
pub fn run<E: Experiment>(
    exp: &E,
    out: &Path,
    mode: Mode,
    force: bool,
    progress: &ProgressBar,
) -> Result<Outcome<E::Cell, E::Summary>, E::Error> {
    mode.check_force(force)?;
    exp.prepare(out, mode, force)?;
    let keys = exp.cells();
    let paths: Vec<PathBuf> = keys.iter().map(|k| exp.cell_path(out, k)).collect();
    let (mut present, mut todo, mut missing) = (Vec::new(), Vec::new(), Vec::new());
    for (i, path) in paths.iter().enumerate() {
        let computes = mode.computes(i);
        if path.is_file() {
            // A shard reads back only its own cells (to check them).
            if computes || mode.summarises() {
                present.push(i);
            }
        } else if computes {
            todo.push(i);
        } else {
            missing.push(i);
        }
    }
    let incomplete = |missing: usize, first: usize| Incomplete {
        cells: exp.cells_dir(out),
        missing,
        total: keys.len(),
        first: file_name(&paths[first]),
        unit: E::UNIT,
    };
    if mode == Mode::Merge
        && let Some(&first) = missing.first()
    {
        return Err(incomplete(missing.len(), first).into());
    }
    exp.schedule(&keys, &mut todo, mode);
    exp.plan(
        &todo.iter().map(|&i| &keys[i]).collect::<Vec<_>>(),
        progress,
    );

    let mut slots: Vec<Option<E::Cell>> = (0..keys.len()).map(|_| None).collect();
    for &i in &present {
        let bytes = std::fs::read(&paths[i]).map_err(store::io_err(&paths[i]))?;
        slots[i] = Some(exp.decode(&paths[i], &bytes, &keys[i])?);
    }
    let one = |&i: &usize| -> Result<(usize, E::Cell), E::Error> {
        let (key, path) = (&keys[i], &paths[i]);
        let cell = exp.compute(out, key, progress)?;
        let bytes = exp.encode(path, key, &cell)?;
        store::write_atomic(path, &bytes)?;
        let cell = if E::READ_BACK {
            exp.decode(path, &bytes, key)?
        } else {
            cell
        };
        Ok((i, cell))
    };
    let done: Vec<(usize, E::Cell)> = if E::PARALLEL {
        todo.par_iter()
            .with_max_len(1)
            .map(one)
            .collect::<Result<_, _>>()?
    } else {
        todo.iter().map(one).collect::<Result<_, _>>()?
    };
    for (i, cell) in done {
        slots[i] = Some(cell);
    }

    let (computed, skipped) = (todo.len(), present.len());
    if !mode.summarises() {
        return Ok(Outcome {
            cells: slots.into_iter().flatten().collect(),
            computed,
            skipped,
            left_to_others: missing.len(),
            summary: None,
        });
    }
    if let Some(first) = slots.iter().position(Option::is_none) {
        // Only when a cell vanished: every cell was read or computed above.
        let missing = slots.iter().filter(|s| s.is_none()).count();
        return Err(incomplete(missing, first).into());
    }
    let cells: Vec<E::Cell> = slots.into_iter().flatten().collect();
    let summary = exp.summarise(out, &cells)?;
    Ok(Outcome {
        cells,
        computed,
        skipped,
        left_to_others: 0,
        summary: Some(summary),
    })
}

/// The file name of `path`, as the errors name a cell.
fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// A lazily built input that several cells share (a simulated sequence),
/// kept for one key at a time: [`Shared::get_or_try_build`] returns the
/// value for `key`, building it (and dropping the previous one) when the
/// slot holds another key or none. Safe to use from parallel cells (a
/// builder holds the slot; the others wait for it).
#[derive(Debug)]
pub struct Shared<K, V> {
    slot: Mutex<Option<(K, Arc<V>)>>,
}

impl<K, V> Default for Shared<K, V> {
    fn default() -> Self {
        Shared {
            slot: Mutex::new(None),
        }
    }
}

impl<K: PartialEq + Clone, V> Shared<K, V> {
    /// The value for `key`: the one kept, or a new one from `build`.
    pub fn get_or_try_build<E>(
        &self,
        key: &K,
        build: impl FnOnce() -> Result<V, E>,
    ) -> Result<Arc<V>, E> {
        let mut slot = self.slot.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((k, v)) = slot.as_ref()
            && k == key
        {
            return Ok(Arc::clone(v));
        }
        // Drop the previous value before building the next one.
        *slot = None;
        let v = Arc::new(build()?);
        *slot = Some((key.clone(), Arc::clone(&v)));
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use serde::{Deserialize, Serialize};

    use super::*;
    use crate::experiments::shard::Shard;

    /// A toy experiment of 4 cells: cell `k` is `k · factor`, stored as text.
    struct Toy {
        factor: u64,
        computed: AtomicUsize,
    }

    #[derive(Debug, Serialize, Deserialize)]
    struct ToyParams {
        factor: u64,
    }

    impl Record for ToyParams {
        fn fields(&self) -> Vec<(&'static str, String)> {
            vec![("factor", self.factor.to_string())]
        }
    }

    #[derive(Debug, thiserror::Error)]
    enum ToyError {
        #[error(transparent)]
        Store(#[from] StoreError),
        #[error(transparent)]
        Shard(#[from] ShardError),
        #[error(transparent)]
        Incomplete(#[from] Incomplete),
        #[error("bad cell")]
        Bad,
    }

    impl Experiment for Toy {
        type Params = ToyParams;
        type Key = u64;
        type Cell = u64;
        type Summary = u64;
        type Error = ToyError;

        fn store<'a>(&'a self, out: &'a Path) -> Store<'a> {
            Store {
                dir: out,
                experiment: "toy",
                leftovers: &["cells"],
                outputs: &["summary.txt"],
            }
        }

        fn params(&self) -> ToyParams {
            ToyParams {
                factor: self.factor,
            }
        }

        fn cells(&self) -> Vec<u64> {
            (0..4).collect()
        }

        fn cell_path(&self, out: &Path, k: &u64) -> PathBuf {
            out.join("cells").join(format!("{k}.txt"))
        }

        fn decode(&self, _: &Path, bytes: &[u8], _: &u64) -> Result<u64, ToyError> {
            std::str::from_utf8(bytes)
                .ok()
                .and_then(|s| s.parse().ok())
                .ok_or(ToyError::Bad)
        }

        fn encode(&self, _: &Path, _: &u64, cell: &u64) -> Result<Vec<u8>, ToyError> {
            Ok(cell.to_string().into_bytes())
        }

        fn compute(&self, _: &Path, k: &u64, _: &ProgressBar) -> Result<u64, ToyError> {
            self.computed.fetch_add(1, Ordering::Relaxed);
            Ok(k * self.factor)
        }

        fn summarise(&self, out: &Path, cells: &[u64]) -> Result<u64, ToyError> {
            let sum = cells.iter().sum();
            store::write_atomic(&out.join("summary.txt"), format!("{sum}").as_bytes())?;
            Ok(sum)
        }
    }

    fn toy(factor: u64) -> Toy {
        Toy {
            factor,
            computed: AtomicUsize::new(0),
        }
    }

    fn counts<S>(o: &Outcome<u64, S>) -> (usize, usize, usize) {
        (o.computed, o.skipped, o.left_to_others)
    }

    #[test]
    fn the_driver_resumes_shards_merges_and_starts_over() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path();
        let summary = out.join("summary.txt");
        let hidden = ProgressBar::hidden();
        let shard = |k| Mode::Shard(Shard::new(k, 2).unwrap());

        // A shard computes only its cells (0 and 2) and writes no summary.
        let exp = toy(10);
        let a = run(&exp, out, shard(1), false, &hidden).unwrap();
        assert_eq!((counts(&a), a.cells.clone()), ((2, 0, 2), vec![0, 20]));
        assert!(a.summary.is_none() && !summary.exists());
        assert!(out.join("cells/2.txt").is_file() && !out.join("cells/1.txt").exists());

        // A merge with cells missing fails with the one error, writing nothing.
        match run(&exp, out, Mode::Merge, false, &hidden) {
            Err(ToyError::Incomplete(e)) => {
                assert_eq!((e.missing, e.total, e.first.as_str()), (2, 4, "1.txt"));
                assert_eq!(e.cells, out.join("cells"));
                assert!(
                    e.to_string().starts_with("merge: 2 of 4 cells are missing"),
                    "{e}"
                );
            }
            other => panic!("expected 2 of 4 missing, got {other:?}"),
        }
        assert!(!summary.exists());

        // The other shard (the first one's cells are there: none left to
        // others), then the merge: nothing computed, every cell read.
        let b = run(&exp, out, shard(2), false, &hidden).unwrap();
        assert_eq!((counts(&b), b.cells.clone()), ((2, 0, 0), vec![10, 30]));
        let m = run(&exp, out, Mode::Merge, false, &hidden).unwrap();
        assert_eq!((counts(&m), m.summary), ((0, 4, 0), Some(60)));
        assert_eq!(std::fs::read_to_string(&summary).unwrap(), "60");
        assert_eq!(exp.computed.load(Ordering::Relaxed), 4);

        // Resume: only the deleted cell is computed.
        std::fs::remove_file(out.join("cells/3.txt")).unwrap();
        let r = run(&exp, out, Mode::All, false, &hidden).unwrap();
        assert_eq!(
            (counts(&r), r.cells.clone()),
            ((1, 3, 0), vec![0, 10, 20, 30])
        );
        assert_eq!(exp.computed.load(Ordering::Relaxed), 5);

        // Other parameters: refused without --force; --force starts over.
        let other = toy(100);
        match run(&other, out, Mode::All, false, &hidden) {
            Err(ToyError::Store(StoreError::Mismatch {
                field: "factor", ..
            })) => {}
            r => panic!("expected a factor mismatch, got {r:?}"),
        }
        assert!(matches!(
            run(&other, out, shard(1), true, &hidden),
            Err(ToyError::Shard(ShardError::WithForce))
        ));
        assert!(matches!(
            run(&other, out, Mode::Merge, true, &hidden),
            Err(ToyError::Shard(ShardError::MergeWithForce))
        ));
        let f = run(&other, out, Mode::All, true, &hidden).unwrap();
        assert_eq!((counts(&f), f.summary), ((4, 0, 0), Some(600)));
        assert_eq!(std::fs::read_to_string(&summary).unwrap(), "600");
    }

    #[test]
    fn a_shared_input_is_built_once_per_key() {
        let shared: Shared<u32, String> = Shared::default();
        let builds = AtomicUsize::new(0);
        let get = |k: u32| {
            shared
                .get_or_try_build(&k, || {
                    builds.fetch_add(1, Ordering::Relaxed);
                    Ok::<_, ()>(format!("seq{k}"))
                })
                .unwrap()
        };
        assert_eq!(*get(1), "seq1");
        assert_eq!(*get(1), "seq1");
        assert_eq!(builds.load(Ordering::Relaxed), 1);
        assert_eq!(*get(2), "seq2");
        assert_eq!(builds.load(Ordering::Relaxed), 2);
        let failed = shared.get_or_try_build(&3, || Err::<String, _>("no"));
        assert_eq!(failed.unwrap_err(), "no");
        assert_eq!(*get(3), "seq3");
    }
}
