//! Loading `sequence.ron` without holding its text, or its parse, whole.
//!
//! The `sequence.ron` of a long sequence is megabytes of RON: a frame entry
//! and a ground-truth row per frame. [`streamed`] reads it through a small
//! buffer, splits the three per-frame lists (`frames`, `ground_truth`,
//! `ground_truth_joints`) into their elements, parses each element on its
//! own and converts it straight into the validated form; the depth paths
//! are not kept when they follow [`crate::frame_file_name`]. So neither the
//! text nor a [`SequenceDef`] of every frame is ever in memory, only the
//! [`Sequence`] itself. The other fields (camera, objects, robots, …) are
//! small: their text is kept and parsed as one `SequenceDef` with an empty
//! frame list.
//!
//! The streamed path takes only what it fully understands: anything else —
//! a RON extension attribute (`#![enable(…)]`), a raw string or a character
//! literal outside an element, a nested block comment, an element that does
//! not parse, any field that does not validate — makes it give up
//! ([`None`]), and [`Sequence::load`] then reads the file whole
//! ([`Sequence::from_def`]). That path gives the same sequence, or the error
//! it always gave (naming the file and the field), so the streamed path never
//! has to produce an error of its own.

use std::collections::HashSet;
use std::fs::File;
use std::io::{BufRead, BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use depth_render::QuaternionPoseDef;
use nalgebra::Isometry3;

use crate::file::{FrameDef, SequenceDef};
use crate::{
    DepthSource, Sequence, SequenceError, SequenceMeta, SequenceRobot, frame_file_name,
    poses_from_defs, robots_from_defs, validate_meta,
};

/// The streamed path gave up: the caller reads the file whole instead.
struct GiveUp;

/// A step of the streamed parse.
type Step<T> = Result<T, GiveUp>;

/// The bytes of a buffered reader, one at a time, with one byte of look-ahead.
struct Scanner<R> {
    r: R,
    /// Bytes consumed so far.
    pos: u64,
    /// Where the last list [`list`](Self::list) read began (its `[`).
    list_at: u64,
    /// The I/O error that made the last step give up, if one did.
    io_error: Option<std::io::Error>,
}

impl<R: BufRead> Scanner<R> {
    /// The next byte without consuming it (`None` at the end).
    fn peek(&mut self) -> Step<Option<u8>> {
        match self.r.fill_buf() {
            Ok(b) => Ok(b.first().copied()),
            Err(e) => {
                self.io_error = Some(e);
                Err(GiveUp)
            }
        }
    }

    /// Consumes the byte [`peek`](Self::peek) saw.
    fn bump(&mut self) {
        self.r.consume(1);
        self.pos += 1;
    }

    /// The next byte, consumed.
    fn next_byte(&mut self) -> Step<Option<u8>> {
        let b = self.peek()?;
        if b.is_some() {
            self.bump();
        }
        Ok(b)
    }

    /// Consumes `c` or gives up.
    fn expect(&mut self, c: u8) -> Step<()> {
        if self.next_byte()? == Some(c) {
            Ok(())
        } else {
            Err(GiveUp)
        }
    }

    /// Skips ASCII whitespace and comments.
    fn skip_blank(&mut self) -> Step<()> {
        let mut scratch = Vec::new();
        loop {
            match self.peek()? {
                Some(b' ' | b'\t' | b'\n' | b'\r') => self.bump(),
                Some(b'/') => {
                    self.bump();
                    scratch.clear();
                    self.comment(&mut scratch)?;
                }
                _ => return Ok(()),
            }
        }
    }

    /// After a `/`: a line comment or a (not nested) block comment, copied
    /// to `out` with its `/`.
    fn comment(&mut self, out: &mut Vec<u8>) -> Step<()> {
        out.push(b'/');
        match self.next_byte()? {
            Some(b'/') => {
                out.push(b'/');
                while let Some(b) = self.next_byte()? {
                    out.push(b);
                    if b == b'\n' {
                        break;
                    }
                }
                Ok(())
            }
            Some(b'*') => {
                out.push(b'*');
                let mut prev = 0u8;
                loop {
                    let b = self.next_byte()?.ok_or(GiveUp)?;
                    out.push(b);
                    match (prev, b) {
                        (b'*', b'/') => return Ok(()),
                        // Nested block comments: leave them to the whole-file parser.
                        (b'/', b'*') => return Err(GiveUp),
                        _ => {}
                    }
                    prev = b;
                }
            }
            _ => Err(GiveUp),
        }
    }

    /// An identifier (`[A-Za-z0-9_]*`, possibly empty).
    fn ident(&mut self) -> Step<String> {
        let mut s = String::new();
        while let Some(b) = self.peek()? {
            if b.is_ascii_alphanumeric() || b == b'_' {
                s.push(char::from(b));
                self.bump();
            } else {
                break;
            }
        }
        Ok(s)
    }

    /// Copies one value to `out`, up to (not including) the `,`, `)`, `]`
    /// or `}` that ends it outside brackets, strings and comments, and
    /// returns that byte (not consumed).
    fn value(&mut self, out: &mut Vec<u8>) -> Step<u8> {
        let mut depth = 0usize;
        let mut after_ident = false;
        loop {
            let b = self.peek()?.ok_or(GiveUp)?;
            match b {
                b',' | b')' | b']' | b'}' if depth == 0 => return Ok(b),
                b'(' | b'[' | b'{' => depth += 1,
                b')' | b']' | b'}' => depth -= 1,
                b'"' => {
                    self.bump();
                    out.push(b);
                    self.string(out)?;
                    after_ident = false;
                    continue;
                }
                b'/' => {
                    self.bump();
                    self.comment(out)?;
                    after_ident = false;
                    continue;
                }
                // Character literals, and raw or byte strings (`r"…"`,
                // `r#"…"#`, `b"…"`, `br"…"`): leave them to the whole-file parser.
                b'\'' => return Err(GiveUp),
                b'r' | b'b' if !after_ident => {
                    self.bump();
                    out.push(b);
                    if matches!(self.peek()?, Some(b'"' | b'#' | b'r' | b'\'')) {
                        return Err(GiveUp);
                    }
                    after_ident = true;
                    continue;
                }
                _ => {}
            }
            after_ident = b.is_ascii_alphanumeric() || b == b'_';
            out.push(b);
            self.bump();
        }
    }

    /// After a `"`: the rest of the string, copied to `out`.
    fn string(&mut self, out: &mut Vec<u8>) -> Step<()> {
        loop {
            let b = self.next_byte()?.ok_or(GiveUp)?;
            out.push(b);
            match b {
                b'"' => return Ok(()),
                b'\\' => out.push(self.next_byte()?.ok_or(GiveUp)?),
                _ => {}
            }
        }
    }

    /// A list `[e, e, …]` (a trailing comma allowed), each element's text
    /// handed to `each` in order.
    fn list(&mut self, mut each: impl FnMut(&str) -> Step<()>) -> Step<()> {
        self.list_at = self.pos;
        self.expect(b'[')?;
        let mut buf = Vec::new();
        loop {
            self.skip_blank()?;
            if self.peek()? == Some(b']') {
                self.bump();
                return Ok(());
            }
            buf.clear();
            let end = self.value(&mut buf)?;
            each(std::str::from_utf8(&buf).map_err(|_| GiveUp)?)?;
            self.bump();
            match end {
                b',' => {}
                b']' => return Ok(()),
                _ => return Err(GiveUp),
            }
        }
    }

    /// `None` (false) or `Some([e, …])` (true, each element handed to `each`).
    fn option_list(&mut self, each: impl FnMut(&str) -> Step<()>) -> Step<bool> {
        match self.ident()?.as_str() {
            "None" => Ok(false),
            "Some" => {
                self.expect(b'(')?;
                self.skip_blank()?;
                self.list(each)?;
                self.skip_blank()?;
                self.expect(b')')?;
                Ok(true)
            }
            _ => Err(GiveUp),
        }
    }
}

/// Parses one element of a per-frame list.
fn element<T: serde::de::DeserializeOwned>(text: &str) -> Step<T> {
    ron::from_str(text).map_err(|_| GiveUp)
}

/// A sequence read by [`streamed`]: the sequence and, when its ground truth
/// was left in the file, where.
pub(crate) struct Streamed {
    pub(crate) seq: Sequence,
    pub(crate) truth: Option<GroundTruthFile>,
}

/// `dir/sequence.ron` (at `path`, named `origin`) read and validated
/// without holding its text or its per-frame parse (see the module docs);
/// `None` when the file should be read whole instead. With `keep_truth`
/// the ground truth is in the sequence; without, it is validated and left
/// in the file ([`Streamed::truth`]).
pub(crate) fn streamed(
    path: &Path,
    dir: &Path,
    origin: &str,
    keep_truth: bool,
) -> Option<Streamed> {
    let mut s = open_at(path, 0).ok()?;
    parse(&mut s, path, dir, origin, keep_truth).ok()
}

/// A scanner over `path` from byte `at`.
fn open_at(path: &Path, at: u64) -> std::io::Result<Scanner<BufReader<File>>> {
    let mut file = File::open(path)?;
    if at > 0 {
        file.seek(SeekFrom::Start(at))?;
    }
    Ok(Scanner {
        r: BufReader::with_capacity(64 * 1024, file),
        pos: at,
        list_at: 0,
        io_error: None,
    })
}

/// The streamed parse proper ([`streamed`]).
fn parse<R: BufRead>(
    s: &mut Scanner<R>,
    path: &Path,
    dir: &Path,
    origin: &str,
    keep_truth: bool,
) -> Step<Streamed> {
    s.skip_blank()?;
    let name = s.ident()?;
    if !(name.is_empty() || name == "SequenceDef") {
        return Err(GiveUp);
    }
    s.expect(b'(')?;
    let mut rest = String::from("(");
    let mut seen = HashSet::new();
    let mut times = Vec::new();
    // Every frame's PNG path, once one does not follow `frame_file_name`.
    let mut listed: Option<Vec<PathBuf>> = None;
    let mut ground_truth: Option<Vec<Vec<Isometry3<f64>>>> = None;
    let mut ground_truth_joints: Option<Vec<Vec<Vec<f64>>>> = None;
    // Where the lists left in the file begin, and how many rows they have.
    let mut poses_at: Option<(u64, usize)> = None;
    let mut joints_at: Option<(u64, usize)> = None;
    loop {
        s.skip_blank()?;
        if s.peek()? == Some(b')') {
            s.bump();
            break;
        }
        let field = s.ident()?;
        if field.is_empty() || !seen.insert(field.clone()) {
            return Err(GiveUp);
        }
        s.expect(b':')?;
        s.skip_blank()?;
        match field.as_str() {
            "frames" => {
                s.list(|text| {
                    let f: FrameDef = element(text)?;
                    if f.depth.trim().is_empty() {
                        return Err(GiveUp);
                    }
                    let i = times.len();
                    let p = dir.join(&f.depth);
                    if !p.is_file() {
                        return Err(GiveUp);
                    }
                    match &mut listed {
                        None if f.depth == frame_file_name(i) => {}
                        None => {
                            let mut all: Vec<PathBuf> =
                                (0..i).map(|k| dir.join(frame_file_name(k))).collect();
                            all.push(p);
                            listed = Some(all);
                        }
                        Some(all) => all.push(p),
                    }
                    times.push(f.time);
                    Ok(())
                })?;
                rest.push_str("frames: [],");
            }
            "ground_truth" | "ground_truth_joints" if !keep_truth => {
                let mut rows = 0;
                let some = s.option_list(|_| {
                    rows += 1;
                    Ok(())
                })?;
                if some {
                    let at = Some((s.list_at, rows));
                    match field.as_str() {
                        "ground_truth" => poses_at = at,
                        _ => joints_at = at,
                    }
                }
            }
            "ground_truth" => {
                let mut rows = Vec::new();
                let some = s.option_list(|text| {
                    let row: Vec<QuaternionPoseDef> = element(text)?;
                    rows.push(pose_row(&row, "ground_truth", origin).map_err(|_| GiveUp)?);
                    Ok(())
                })?;
                if some {
                    rows.shrink_to_fit();
                    ground_truth = Some(rows);
                }
            }
            "ground_truth_joints" => {
                let mut rows = Vec::new();
                let some = s.option_list(|text| {
                    rows.push(element(text)?);
                    Ok(())
                })?;
                if some {
                    rows.shrink_to_fit();
                    ground_truth_joints = Some(rows);
                }
            }
            _ => {
                let mut v = Vec::new();
                s.value(&mut v)?;
                rest.push_str(&field);
                rest.push(':');
                rest.push_str(std::str::from_utf8(&v).map_err(|_| GiveUp)?);
                rest.push(',');
            }
        }
        s.skip_blank()?;
        match s.next_byte()? {
            Some(b',') => {}
            Some(b')') => break,
            _ => return Err(GiveUp),
        }
    }
    s.skip_blank()?;
    if s.peek()?.is_some() {
        return Err(GiveUp);
    }
    rest.push(')');
    // The small fields, with the frame list empty (a file without `frames`
    // fails here, as it does whole).
    let def: SequenceDef = ron::from_str(&rest).map_err(|_| GiveUp)?;
    let initial_poses =
        poses_from_defs(&def.initial_poses, "initial_poses", origin).map_err(|_| GiveUp)?;
    let robots = robots_from_defs(&def.robots, dir, origin).map_err(|_| GiveUp)?;
    times.shrink_to_fit();
    let meta = SequenceMeta {
        camera: def.camera,
        depth_scale: def.depth_scale,
        objects: def.objects,
        times,
        initial_poses,
        ground_truth,
        robots,
        ground_truth_joints,
    };
    validate_meta(&meta, origin).map_err(|_| GiveUp)?;
    let n = meta.times.len();
    let truth = match (poses_at, joints_at) {
        (None, None) => None,
        (p, j) => {
            if p.is_some_and(|(_, rows)| rows != n) || j.is_some_and(|(_, rows)| rows != n) {
                return Err(GiveUp);
            }
            let file = GroundTruthFile {
                path: path.to_path_buf(),
                origin: origin.to_string(),
                poses_at: p.map(|(at, _)| at),
                joints_at: j.map(|(at, _)| at),
                frames: n,
                objects: meta.objects.len(),
                robots: meta.robots.clone(),
            };
            // Every row is checked now, so that the file's errors are the
            // whole-file reader's (the caller reads it whole on `GiveUp`).
            let mut rows = file.rows().map_err(|_| GiveUp)?;
            while rows.next_row().map_err(|_| GiveUp)?.is_some() {}
            Some(file)
        }
    };
    let source = match listed {
        None => DepthSource::Numbered(dir.to_path_buf()),
        Some(all) => DepthSource::Files(all),
    };
    Ok(Streamed {
        seq: Sequence::from_parts(origin.to_string(), meta, source),
        truth,
    })
}

/// One row of file poses converted (`field` names the list in errors),
/// with no spare capacity.
fn pose_row(
    row: &[QuaternionPoseDef],
    field: &str,
    origin: &str,
) -> Result<Vec<Isometry3<f64>>, SequenceError> {
    let mut out = Vec::with_capacity(row.len());
    out.extend(poses_from_defs(row, field, origin)?);
    Ok(out)
}

/// The ground truth of a sequence left in its `sequence.ron`
/// ([`Sequence::load_streaming`]), to be read one frame at a time with
/// [`rows`](Self::rows). Validated when the sequence was loaded.
#[derive(Debug, Clone)]
pub struct GroundTruthFile {
    path: PathBuf,
    origin: String,
    /// Where the `ground_truth` list begins (its `[`), if there is one.
    poses_at: Option<u64>,
    /// Where the `ground_truth_joints` list begins, if there is one.
    joints_at: Option<u64>,
    frames: usize,
    objects: usize,
    robots: Vec<SequenceRobot>,
}

impl GroundTruthFile {
    /// Whether the file gives the boxes' poses (`ground_truth`).
    pub fn has_poses(&self) -> bool {
        self.poses_at.is_some()
    }

    /// Whether the file gives the robots' joints (`ground_truth_joints`).
    pub fn has_joints(&self) -> bool {
        self.joints_at.is_some()
    }

    /// Number of rows (the sequence's frames).
    pub fn frame_count(&self) -> usize {
        self.frames
    }

    /// The rows from the first frame on: the file opened again at each list.
    pub fn rows(&self) -> Result<GroundTruthRows, SequenceError> {
        let open = |at: Option<u64>| -> Result<_, SequenceError> {
            at.map(|at| open_at(&self.path, at).map_err(|e| SequenceError::io(&self.path, e)))
                .transpose()
        };
        Ok(GroundTruthRows {
            poses: open(self.poses_at)?,
            joints: open(self.joints_at)?,
            file: self.clone(),
            next: 0,
            buf: Vec::new(),
        })
    }
}

/// The rows of a [`GroundTruthFile`], read one frame at a time
/// ([`next_row`](Self::next_row)); nothing but the current row is held.
pub struct GroundTruthRows {
    file: GroundTruthFile,
    poses: Option<Scanner<BufReader<File>>>,
    joints: Option<Scanner<BufReader<File>>>,
    next: usize,
    buf: Vec<u8>,
}

impl std::fmt::Debug for GroundTruthRows {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GroundTruthRows")
            .field("file", &self.file.path)
            .field("next", &self.next)
            .finish_non_exhaustive()
    }
}

/// One frame's ground truth ([`GroundTruthRows::next_row`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruthRow {
    /// Camera-from-object of every object, in `objects` order (`None`
    /// without `ground_truth`).
    pub poses: Option<Vec<Isometry3<f64>>>,
    /// One joint vector per robot, in `robots` order (`None` without
    /// `ground_truth_joints`).
    pub joints: Option<Vec<Vec<f64>>>,
}

impl GroundTruthRows {
    /// The file the rows come from.
    pub fn file(&self) -> &GroundTruthFile {
        &self.file
    }

    /// The next frame's row, validated as [`Sequence::load`] validates it
    /// (`None` after the last frame). An error (the file changed since it
    /// was loaded) names the file and the row, e.g. `ground_truth[3]`.
    pub fn next_row(&mut self) -> Result<Option<GroundTruthRow>, SequenceError> {
        let f = self.next;
        if f >= self.file.frames {
            return Ok(None);
        }
        let GroundTruthRows {
            file,
            poses,
            joints,
            buf,
            ..
        } = self;
        let poses = match poses {
            None => None,
            Some(s) => {
                let field = format!("ground_truth[{f}]");
                let row: Vec<QuaternionPoseDef> = read_row(s, buf, file, f, &field)?;
                if row.len() != file.objects {
                    return Err(SequenceError::invalid(
                        &file.origin,
                        field,
                        format!(
                            "has {} poses but there are {} objects",
                            row.len(),
                            file.objects
                        ),
                    ));
                }
                Some(pose_row(&row, &field, &file.origin)?)
            }
        };
        let joints = match joints {
            None => None,
            Some(s) => {
                let field = format!("ground_truth_joints[{f}]");
                let row: Vec<Vec<f64>> = read_row(s, buf, file, f, &field)?;
                if row.len() != file.robots.len() {
                    return Err(SequenceError::invalid(
                        &file.origin,
                        field,
                        format!(
                            "has {} joint vectors but there are {} robots",
                            row.len(),
                            file.robots.len()
                        ),
                    ));
                }
                for (k, (q, r)) in row.iter().zip(&file.robots).enumerate() {
                    crate::robots::check_joints(
                        r,
                        q,
                        &format!("{field}[{k}]"),
                        false,
                        &file.origin,
                    )?;
                }
                Some(row)
            }
        };
        self.next += 1;
        Ok(Some(GroundTruthRow { poses, joints }))
    }
}

/// Row `f` of the list `s` is reading (`field` names it in errors).
fn read_row<T: serde::de::DeserializeOwned>(
    s: &mut Scanner<BufReader<File>>,
    buf: &mut Vec<u8>,
    file: &GroundTruthFile,
    f: usize,
    field: &str,
) -> Result<T, SequenceError> {
    let unreadable = |s: &mut Scanner<BufReader<File>>, what: &str| match s.io_error.take() {
        Some(e) => SequenceError::io(&file.path, e),
        None => SequenceError::invalid(&file.origin, field, what.to_string()),
    };
    let mut text = || -> Step<()> {
        if f == 0 {
            s.expect(b'[')?;
        }
        s.skip_blank()?;
        buf.clear();
        match s.value(buf)? {
            b',' | b']' => s.bump(),
            _ => return Err(GiveUp),
        }
        Ok(())
    };
    if text().is_err() {
        return Err(unreadable(
            s,
            "is not one row of the list (the file changed since it was loaded?)",
        ));
    }
    let text = std::str::from_utf8(buf).map_err(|_| unreadable(s, "is not UTF-8"))?;
    ron::from_str(text)
        .map_err(|e| SequenceError::invalid(&file.origin, field, format!("not a valid row: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two boxes' ground truth over three frames, as the writer writes it.
    const WRITTEN: &str = r#"(
    camera: (width: 8, height: 6, fx: 7.25, fy: 7.25, cx: 4.0, cy: 3.0),
    depth_scale: 0.001,
    objects: [(name: "box0", shape: Box(size: (0.1, 0.15, 0.2))), (name: "box1", shape: Box(size: (0.2, 0.1, 0.1)))],
    frames: [(time: 0.0, depth: "depth/000000.png"), (time: 0.03333333333333333, depth: "depth/000001.png"), (time: 0.06666666666666667, depth: "depth/000002.png")],
    initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.1, 0.0, 1.5), rotation: (0.0, 0.7071067811865476, 0.0, 0.7071067811865476))],
    ground_truth: Some([
        [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.1, 0.0, 1.5), rotation: (0.0, 0.7071067811865476, 0.0, 0.7071067811865476))],
        [(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.1, 0.002, 1.5), rotation: (0.01, 0.7071, 0.0, 0.7071))],
        [(translation: (0.002, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.1, 0.004, 1.5), rotation: (0.0, 0.0, 0.3826834323650898, 0.9238795325112867))],
    ]),
)
"#;

    /// Writes `ron` as `dir/sequence.ron` and an (empty) file for every
    /// `depth` path it names: only their existence is checked on loading.
    fn write(dir: &Path, ron: &str) {
        std::fs::create_dir_all(dir.join("depth")).unwrap();
        for i in 0..3 {
            std::fs::write(dir.join(frame_file_name(i)), b"").unwrap();
            std::fs::write(dir.join(format!("depth/f{i}.png")), b"").unwrap();
        }
        std::fs::write(dir.join(crate::SEQUENCE_FILE), ron).unwrap();
    }

    /// Everything a sequence holds, as text (the frames' paths included;
    /// each robot by its description, name, root pose and joints).
    fn summary(seq: &Sequence) -> String {
        let paths: Vec<_> = (0..seq.frame_count()).map(|i| seq.frame_path(i)).collect();
        let robots: Vec<_> = seq
            .robots()
            .iter()
            .map(|r| {
                (
                    r.name(),
                    r.description_file(),
                    r.description_text(),
                    r.root_pose_override(),
                    r.initial_joints(),
                )
            })
            .collect();
        format!(
            "{} {:?} {} {:?} {:?} {:?} {:?} {:?} {robots:?} {paths:?}",
            seq.origin(),
            seq.camera(),
            seq.depth_scale(),
            seq.objects(),
            seq.times(),
            seq.initial_poses(),
            seq.ground_truth(),
            seq.ground_truth_joints(),
        )
    }

    /// Reads every row of `file`.
    fn all_rows(file: &GroundTruthFile) -> Vec<GroundTruthRow> {
        let mut rows = file.rows().unwrap();
        let mut out = Vec::new();
        while let Some(r) = rows.next_row().unwrap() {
            out.push(r);
        }
        out
    }

    /// Checks that [`Sequence::load_streaming`] of `dir` gives `whole`
    /// without its ground truth, and the ground truth row by row.
    fn check_streaming(dir: &Path, whole: &Sequence) {
        let (seq, file) = Sequence::load_streaming(dir).unwrap();
        assert!(seq.ground_truth().is_none() && seq.ground_truth_joints().is_none());
        let mut bare = whole.meta();
        bare.ground_truth = None;
        bare.ground_truth_joints = None;
        let bare = Sequence::from_parts(whole.origin.clone(), bare, whole.source.clone());
        assert!(summary(&seq) == summary(&bare));
        let has = whole.ground_truth().is_some() || whole.ground_truth_joints().is_some();
        assert_eq!(file.is_some(), has);
        let Some(file) = file else { return };
        assert_eq!(file.has_poses(), whole.ground_truth().is_some());
        assert_eq!(file.has_joints(), whole.ground_truth_joints().is_some());
        assert_eq!(file.frame_count(), whole.frame_count());
        let rows = all_rows(&file);
        assert_eq!(rows.len(), whole.frame_count());
        for (f, r) in rows.iter().enumerate() {
            assert_eq!(r.poses.as_deref(), whole.ground_truth().map(|g| &g[f][..]));
            assert_eq!(
                r.joints.as_deref(),
                whole.ground_truth_joints().map(|g| &g[f][..])
            );
        }
        // Read again from the start: the same rows.
        assert_eq!(all_rows(&file), rows);
    }

    /// Loads `dir` both ways: (streamed, read whole).
    fn both(dir: &Path) -> (Option<Sequence>, Result<Sequence, SequenceError>) {
        let path = dir.join(crate::SEQUENCE_FILE);
        let streamed = streamed(&path, dir, &path.display().to_string(), true).map(|s| s.seq);
        (streamed, Sequence::load_whole(dir))
    }

    #[test]
    fn streamed_and_whole_loads_give_the_same_sequence() {
        let abs = tempfile::tempdir().unwrap();
        let abs_png = abs.path().join("a.png");
        std::fs::write(&abs_png, b"").unwrap();
        let variants = [
            WRITTEN.to_string(),
            // Named, commented, with trailing commas and odd spacing.
            WRITTEN
                .replacen("(\n", "SequenceDef( // the struct's name\n", 1)
                .replace("depth_scale:", "/* metres, (per unit], */ depth_scale:")
                .replace("Some([\n", "Some( [ // rows, one per frame\n")
                .replace("]),\n)", "] ) ,\n) // done\n")
                .replace(
                    "(time: 0.0, ",
                    "( /* first, ] */ time: 0.0, // frame 0 ]\n ",
                ),
            // Paths not named by index (one absolute), fields in another
            // order, no ground truth, an unknown field.
            WRITTEN
                .replace("depth/000001.png", "depth/f1.png")
                .replace("depth/000002.png", &abs_png.display().to_string())
                .replace("ground_truth: Some([", "ground_truth: None, extra: Some([")
                .replacen("    depth_scale: 0.001,\n", "", 1)
                .replace("\n)\n", "\n    depth_scale: 0.001,\n)\n"),
            // A name with every character the splitter looks at.
            WRITTEN.replace("\"box1\"", r#""b,o)x]1\" /* // ""#),
        ];
        for (k, ron) in variants.iter().enumerate() {
            let dir = tempfile::tempdir().unwrap();
            write(dir.path(), ron);
            let (fast, whole) = both(dir.path());
            let whole = whole.unwrap_or_else(|e| panic!("variant {k}: {e}"));
            let fast = fast.unwrap_or_else(|| panic!("variant {k} was not streamed"));
            assert_eq!(summary(&fast), summary(&whole), "variant {k}");
            check_streaming(dir.path(), &whole);
            assert!(fast.ground_truth().is_some() == (k != 2), "variant {k}");
            let numbered = matches!(fast.source, DepthSource::Numbered(_));
            assert_eq!(numbered, k != 2, "variant {k}");
        }
    }

    #[test]
    fn robot_sequences_stream_the_same_too() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let robot = crate::SequenceRobot::from_file(
            "two_arm",
            &repo.join("assets/robots/two_arm.ron"),
            None,
            Vec::new(),
        )
        .unwrap();
        let q0 = robot.tree().initial_q().to_vec();
        let mut q1 = q0.clone();
        q1[0] += 0.01;
        let meta = SequenceMeta {
            camera: depth_render::Camera::KINECT_V1.downsample(80),
            depth_scale: 0.001,
            objects: Vec::new(),
            times: vec![0.0, 0.5],
            initial_poses: Vec::new(),
            ground_truth: None,
            robots: vec![robot.with_initial_joints(q0.clone())],
            ground_truth_joints: Some(vec![vec![q0], vec![q1]]),
        };
        let depths = vec![vec![1.0f32; meta.camera.pixel_count()]; 2];
        let dir = tempfile::tempdir().unwrap();
        Sequence::in_memory(meta, &depths)
            .unwrap()
            .save(dir.path())
            .unwrap();
        let (fast, whole) = both(dir.path());
        let (fast, whole) = (fast.expect("streamed"), whole.unwrap());
        assert!(summary(&fast) == summary(&whole));
        assert_eq!(fast.ground_truth_joints().map(<[_]>::len), Some(2));
        check_streaming(dir.path(), &whole);
    }

    #[test]
    fn files_it_does_not_take_are_read_whole() {
        for ron in [
            format!("#![enable(implicit_some)]\n{WRITTEN}"),
            WRITTEN.replace(r#""depth/000001.png""#, r##"r#"depth/000001.png"#"##),
            WRITTEN.replace("depth_scale:", "/* a /* nested */ comment */ depth_scale:"),
        ] {
            let dir = tempfile::tempdir().unwrap();
            write(dir.path(), &ron);
            let (fast, whole) = both(dir.path());
            assert!(fast.is_none(), "{ron}");
            let loaded = Sequence::load(dir.path()).unwrap();
            assert_eq!(summary(&loaded), summary(&whole.unwrap()));
        }
    }

    #[test]
    fn bad_files_give_the_whole_file_error_naming_the_file_and_field() {
        let row1 = "[(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.1, 0.002, 1.5), rotation: (0.01, 0.7071, 0.0, 0.7071))]";
        let cases = [
            // A malformed row: a pose without its rotation.
            (
                WRITTEN.replace(
                    "(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), ",
                    "(translation: (0.001, 0.0, 1.2)), ",
                ),
                "not a valid sequence",
            ),
            // Wrong counts: a row with one pose for two objects, a row missing.
            (
                WRITTEN.replace(
                    row1,
                    "[(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))]",
                ),
                "ground_truth[1]: has 1 poses but there are 2 objects",
            ),
            (
                WRITTEN.replace(&format!("        {row1},\n"), ""),
                "ground_truth: has 2 rows but there are 3 frames",
            ),
            // NaN and a non-unit quaternion.
            (
                WRITTEN.replace("(0.001, 0.0, 1.2)", "(NaN, 0.0, 1.2)"),
                "ground_truth[1][0]",
            ),
            (
                WRITTEN.replace("(0.01, 0.7071, 0.0, 0.7071)", "(0.5, 0.7071, 0.0, 0.7071)"),
                "ground_truth[1][1]",
            ),
            // Frames: time going back, a missing PNG, an empty path.
            (
                WRITTEN.replace("time: 0.06666666666666667", "time: 0.01"),
                "frames[2].time",
            ),
            (
                WRITTEN.replace("depth/000002.png", "depth/missing.png"),
                "frames[2].depth: no such file",
            ),
            (
                WRITTEN.replace("depth/000002.png", " "),
                "frames[2].depth: must name a PNG file",
            ),
            // The shape of the file: no frames, a field twice, trailing text.
            (
                WRITTEN.replacen("    frames: [", "    frame: [", 1),
                "not a valid sequence",
            ),
            (
                WRITTEN.replace(
                    "depth_scale: 0.001,",
                    "depth_scale: 0.001, depth_scale: 0.001,",
                ),
                "not a valid sequence",
            ),
            (format!("{WRITTEN})"), "not a valid sequence"),
        ];
        for (ron, want) in cases {
            let dir = tempfile::tempdir().unwrap();
            write(dir.path(), &ron);
            let (fast, whole) = both(dir.path());
            assert!(fast.is_none(), "{want}");
            let whole = whole.expect_err(want).to_string();
            let e = Sequence::load(dir.path()).expect_err(want);
            assert!(
                matches!(
                    e,
                    SequenceError::Invalid { .. }
                        | SequenceError::Parse { .. }
                        | SequenceError::Depth { .. }
                ),
                "{e:?}"
            );
            let msg = e.to_string();
            assert_eq!(msg, whole);
            let streaming = Sequence::load_streaming(dir.path()).expect_err(want);
            assert_eq!(streaming.to_string(), whole);
            assert!(msg.contains(want), "{msg} lacks {want}");
            assert!(
                msg.contains("sequence.ron") || msg.contains("missing.png"),
                "{msg}"
            );
            assert!(!msg.contains('\n'), "{msg}");
        }
    }

    #[test]
    fn a_file_changed_after_loading_fails_naming_the_file_and_row() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), WRITTEN);
        let (_, file) = Sequence::load_streaming(dir.path()).unwrap();
        let file = file.expect("ground truth");
        // The same length, row 1's first x now NaN.
        let changed = WRITTEN.replacen("(0.001, 0.0, 1.2)", "(NaN,   0.0, 1.2)", 1);
        assert_eq!(changed.len(), WRITTEN.len());
        std::fs::write(dir.path().join(crate::SEQUENCE_FILE), &changed).unwrap();
        let mut rows = file.rows().unwrap();
        assert!(rows.next_row().unwrap().is_some());
        let e = rows.next_row().unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, SequenceError::Invalid { .. }), "{e:?}");
        assert!(msg.contains("sequence.ron: ground_truth[1][0]"), "{msg}");
        // Cut short: row 2 is no longer a row.
        std::fs::write(
            dir.path().join(crate::SEQUENCE_FILE),
            &WRITTEN[..WRITTEN.len() - 40],
        )
        .unwrap();
        let mut rows = file.rows().unwrap();
        rows.next_row().unwrap();
        rows.next_row().unwrap();
        let msg = rows.next_row().unwrap_err().to_string();
        assert!(msg.contains("sequence.ron: ground_truth[2]: "), "{msg}");
        // Gone.
        std::fs::remove_file(dir.path().join(crate::SEQUENCE_FILE)).unwrap();
        let e = file.rows().unwrap_err();
        assert!(matches!(e, SequenceError::Io { .. }), "{e:?}");
    }
}
