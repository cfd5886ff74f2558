//! Atomic file writes, the workspace's one way of writing a result file.
//!
//! Every file is written to a temporary file next to its destination (same
//! directory, so the same file system), flushed to disk, and renamed into
//! place with [`tempfile`]'s `persist`. An interrupted run never leaves a
//! half-written file under the final name, and a failed write removes its
//! temporary file and leaves the destination as it was. The temporary
//! name is `.<name>.<random>.part`, so concurrent writers of one directory
//! never collide.
//!
//! It lives here, at the bottom of the workspace, because this crate's PNG
//! writer ([`crate::png`]) needs it too; `sequence` (and through it the
//! simulator) and `cpf-tracker` write through it.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// A temporary file beside `path` (same directory), named as the module
/// docs say, with the permissions `File::create` would give: for writers
/// that stream into a file and persist it themselves (e.g. a ROS 2 bag).
pub fn temp_beside(path: &Path) -> io::Result<tempfile::NamedTempFile> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let prefix = format!(".{name}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".part");
    #[cfg(unix)]
    {
        // What `File::create` would give (the umask applies), not
        // tempfile's private 0600: results are for other users to read.
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    builder.tempfile_in(dir)
}

/// Writes `path` atomically (see the module docs) with `write`, which gets
/// a buffered writer on the temporary file (seekable, as image encoders
/// want). On any error the temporary file is removed and the destination
/// is untouched.
pub fn write_atomic_with<T>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&mut File>) -> io::Result<T>,
) -> io::Result<T> {
    let mut tmp = temp_beside(path)?;
    let value = {
        let mut w = BufWriter::new(tmp.as_file_mut());
        let value = write(&mut w)?;
        w.flush()?;
        value
    };
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(value)
}

/// A file written atomically a piece at a time (e.g. a CSV row per frame
/// of a long run): buffered writes go to the temporary file, and
/// [`AtomicFile::commit`] renames it to the final name. Dropped without a
/// commit (an error, a panic, an interrupted run), it removes its temporary
/// file and leaves the destination as it was.
#[derive(Debug)]
pub struct AtomicFile {
    path: std::path::PathBuf,
    out: BufWriter<tempfile::NamedTempFile>,
}

impl AtomicFile {
    /// Starts writing `path` (its temporary file is created now).
    pub fn create(path: &Path) -> io::Result<AtomicFile> {
        Ok(AtomicFile {
            path: path.to_path_buf(),
            out: BufWriter::new(temp_beside(path)?),
        })
    }

    /// The final name.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes, syncs and renames the temporary file to the final name.
    pub fn commit(self) -> io::Result<()> {
        let tmp = self.out.into_inner().map_err(|e| e.into_error())?;
        tmp.as_file().sync_all()?;
        tmp.persist(&self.path).map_err(|e| e.error)?;
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.out.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// Writes `bytes` to `path` atomically (see the module docs).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<std::ffi::OsString> {
        std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect()
    }

    #[test]
    fn writes_replaces_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.csv");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(names(dir.path()), vec![std::ffi::OsString::from("a.csv")]);
    }

    #[test]
    fn failure_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("missing").join("a.csv");
        assert!(write_atomic(&p, b"x").is_err());
        assert!(!p.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        // A writer that fails half-way leaves neither the file nor a temporary.
        let q = dir.path().join("b.csv");
        std::fs::write(&q, b"old").unwrap();
        let r = write_atomic_with(&q, |w| {
            w.write_all(b"half")?;
            Err::<(), _>(io::Error::other("stop"))
        });
        assert_eq!(r.unwrap_err().to_string(), "stop");
        assert_eq!(std::fs::read(&q).unwrap(), b"old");
        assert_eq!(names(dir.path()), vec![std::ffi::OsString::from("b.csv")]);
    }

    #[cfg(unix)]
    #[test]
    fn files_are_readable_by_others_as_file_create_makes_them() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        write_atomic(&a, b"x").unwrap();
        std::fs::write(&b, b"x").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&a), mode(&b));
    }

    #[test]
    fn an_atomic_file_appears_only_when_committed() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("rows.csv");
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"a\n").unwrap();
        f.write_all(b"b\n").unwrap();
        assert!(!p.exists(), "not before the commit");
        f.commit().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"a\nb\n");
        // Dropped without a commit: nothing but the finished file is left.
        let mut g = AtomicFile::create(&p).unwrap();
        g.write_all(b"half").unwrap();
        drop(g);
        assert_eq!(std::fs::read(&p).unwrap(), b"a\nb\n");
        assert_eq!(
            names(dir.path()),
            vec![std::ffi::OsString::from("rows.csv")]
        );
    }
}
