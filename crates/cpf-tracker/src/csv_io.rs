//! The one way this crate writes CSV: serde row structs through the `csv`
//! crate, written atomically ([`depth_render::atomic`]). Numbers that must
//! read the same in every file take a fixed number of decimals with
//! [`fixed`] (`#[serde(serialize_with = "fixed::<4, _>")]`), optional ones
//! with [`opt_fixed`] (an empty field when `None`), and values printed as
//! Rust prints them (`0.4`, `1`, not the `csv` crate's `1.0`) with
//! [`display`]. Long tables are streamed row by row with [`CsvStream`]
//! (same bytes, a temporary file renamed when finished).

use std::io;
use std::path::Path;

use serde::{Serialize, Serializer};

/// Serialises `v` with `N` decimals (`{:.N}`).
pub fn fixed<const N: usize, S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{v:.N$}"))
}

/// Serialises `Some(v)` with `N` decimals and `None` as an empty field.
pub fn opt_fixed<const N: usize, S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) => fixed::<N, S>(v, s),
        None => s.serialize_none(),
    }
}

/// Serialises `v` as `{}` prints it (shortest round-trip, no trailing `.0`).
pub fn display<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(v)
}

/// `rows` as CSV text: the header (the row struct's field names) and one
/// line per row, `\n`-terminated. No rows give no header.
pub fn to_csv<R: Serialize>(rows: impl IntoIterator<Item = R>) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    w.into_inner().map_err(|e| csv::Error::from(e.into_error()))
}

/// Writes `rows` (see [`to_csv`]) to `path` atomically.
pub fn write_csv<R: Serialize>(path: &Path, rows: impl IntoIterator<Item = R>) -> io::Result<()> {
    let bytes = to_csv(rows)?;
    depth_render::atomic::write_atomic(path, &bytes)
}

/// A CSV file written row by row (the bytes [`to_csv`] gives for the same
/// rows) to a temporary file beside `path`, renamed to `path` by
/// [`CsvStream::finish`]; dropped unfinished, it leaves no file behind
/// ([`depth_render::atomic::AtomicFile`]).
#[derive(Debug)]
pub struct CsvStream {
    w: csv::Writer<depth_render::atomic::AtomicFile>,
}

impl CsvStream {
    /// Starts writing `path`.
    pub fn create(path: &Path) -> io::Result<CsvStream> {
        let file = depth_render::atomic::AtomicFile::create(path)?;
        Ok(CsvStream {
            w: csv::Writer::from_writer(file),
        })
    }

    /// Appends one row (the header first, before the first row).
    pub fn write<R: Serialize>(&mut self, row: R) -> Result<(), csv::Error> {
        self.w.serialize(row)
    }

    /// Flushes the rows and renames the file to its final name.
    pub fn finish(self) -> io::Result<()> {
        let file = self.w.into_inner().map_err(|e| e.into_error())?;
        file.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Row<'a> {
        name: &'a str,
        n: usize,
        #[serde(serialize_with = "display")]
        x: f64,
        #[serde(serialize_with = "fixed::<3, _>")]
        y: f64,
        #[serde(serialize_with = "opt_fixed::<4, _>")]
        z: Option<f64>,
    }

    #[test]
    fn formats_as_the_hand_written_csv_did() {
        let rows = [
            Row {
                name: "box0",
                n: 1,
                x: 0.4,
                y: 2.0,
                z: Some(1.23456),
            },
            Row {
                name: "a,\"b\"",
                n: 20,
                x: 1.0,
                y: -0.00049,
                z: None,
            },
        ];
        let text = String::from_utf8(to_csv(&rows).unwrap()).unwrap();
        assert_eq!(
            text,
            "name,n,x,y,z\nbox0,1,0.4,2.000,1.2346\n\"a,\"\"b\"\"\",20,1,-0.000,\n"
        );
    }

    #[test]
    fn a_stream_writes_what_to_csv_does() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        let rows = [("a", 1.5), ("b", 2.0)];
        let mut s = CsvStream::create(&p).unwrap();
        for r in &rows {
            s.write(r).unwrap();
        }
        assert!(!p.exists());
        s.finish().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), to_csv(rows).unwrap());
    }
}
