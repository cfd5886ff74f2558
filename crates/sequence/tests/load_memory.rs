//! Loading a long sequence holds the sequence and nothing else: the text of
//! `sequence.ron` and a parse of all its frames are never in memory
//! (`Sequence::load`), and with the ground truth left in the file nothing
//! per frame is held but the times (`Sequence::load_streaming`). A counting
//! allocator measures the heap; this file holds one test so that no other
//! test allocates beside it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use sequence::{Sequence, frame_file_name};

/// The system allocator, counting the bytes live and their peak.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded unchanged to `System`; only counters are
// updated besides.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract for `alloc` is passed on as is.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract for `dealloc` is passed on as is.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller's contract for `realloc` is passed on as is.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
            let live = LIVE.fetch_add(new_size, Ordering::Relaxed) + new_size;
            PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Writes a sequence of `n` frames of three boxes with ground truth into
/// `dir`, as the writer lays it out (one line per frame and per row; the
/// PNGs are empty files: loading only checks that they exist).
fn write_sequence(dir: &Path, n: usize) {
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    let mut ron = String::from(
        "(\n    camera: (width: 8, height: 6, fx: 7.25, fy: 7.25, cx: 4.0, cy: 3.0),\n    depth_scale: 0.001,\n    objects: [(name: \"box0\", shape: Box(size: (0.1, 0.15, 0.2))), (name: \"box1\", shape: Box(size: (0.2, 0.1, 0.1))), (name: \"box2\", shape: Box(size: (0.1, 0.1, 0.1)))],\n    frames: [\n",
    );
    for i in 0..n {
        std::fs::write(dir.join(frame_file_name(i)), b"").unwrap();
        writeln!(
            ron,
            "        (time: {}, depth: \"{}\"),",
            i as f64 / 30.0,
            frame_file_name(i)
        )
        .unwrap();
    }
    ron.push_str("    ],\n    initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.2, 0.0, 1.4), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (-0.2, 0.0, 1.6), rotation: (0.0, 0.0, 0.0, 1.0))],\n    ground_truth: Some([\n");
    for i in 0..n {
        let x = 0.001 * i as f64;
        writeln!(
            ron,
            "        [(translation: ({x}, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.2, {x}, 1.4), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (-0.2, 0.0, {}), rotation: (0.0, 0.0, 0.0, 1.0))],",
            1.6 + x
        )
        .unwrap();
    }
    ron.push_str("    ]),\n)\n");
    std::fs::write(dir.join("sequence.ron"), ron).unwrap();
}

/// Heap bytes (peak while `f` runs, live after it) beyond those live
/// before; `f`'s result is kept until both are read.
fn measure<T>(f: impl FnOnce() -> T) -> (usize, usize, T) {
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let out = f();
    let peak = PEAK.load(Ordering::Relaxed) - before;
    let after = LIVE.load(Ordering::Relaxed).saturating_sub(before);
    (peak, after, out)
}

#[test]
fn loading_holds_the_sequence_and_nothing_else() {
    let (small, large) = (1_000, 10_000);
    let mut got = Vec::new();
    for n in [small, large] {
        let dir = tempfile::tempdir().unwrap();
        write_sequence(dir.path(), n);
        let text = std::fs::metadata(dir.path().join("sequence.ron"))
            .unwrap()
            .len() as usize;
        let (peak, held, seq) = measure(|| Sequence::load(dir.path()).unwrap());
        assert_eq!(seq.ground_truth().map(<[_]>::len), Some(n));
        drop(seq);
        let (s_peak, s_held, (seq, truth)) =
            measure(|| Sequence::load_streaming(dir.path()).unwrap());
        assert!(seq.ground_truth().is_none() && truth.is_some());
        drop((seq, truth));
        got.push((n, text, peak, held, s_peak, s_held));
    }
    let [
        (_, _, peak0, held0, s_peak0, s_held0),
        (n, text, peak, held, s_peak, s_held),
    ] = got[..]
    else {
        unreachable!()
    };
    let msg = format!("{got:?} (frames, text, peak, held, streaming peak, streaming held)");
    eprintln!("{msg}");
    // `load`: what is held is the times and the ground truth (3 poses of 56
    // bytes, one row allocation), and while loading little more: not the
    // text (about 300 bytes a frame), nor a parse of every frame.
    let per_frame = (held - held0) / (n - small);
    assert!(
        per_frame <= 8 + 3 * 56 + 32,
        "{per_frame} bytes a frame; {msg}"
    );
    // While loading: the spare capacity of the growing per-frame lists.
    assert!(peak - held <= 40 * n + 64 * 1024, "{msg}");
    assert!(peak - held < text / 4, "{msg}");
    assert!(peak0 >= held0, "{msg}");
    // `load_streaming`: the times alone grow with the frames.
    let per_frame = (s_held - s_held0) / (n - small);
    assert!(per_frame <= 8, "{per_frame} bytes a frame; {msg}");
    assert!(s_peak <= s_peak0 + (n - small) * 16 + 64 * 1024, "{msg}");
    assert!(s_held0 <= s_peak0, "{msg}");
}
