//! What each particle carries between evaluations: [`ParticleCache`] (its
//! `cpf` aux data: the poses, footprints and per-pixel terms it was last
//! scored with) and the per-thread list of the pixels an incremental
//! evaluation re-scores.

use depth_render::raster::PreparedBox;
use depth_render::rect::PixelRect;
use nalgebra::Isometry3;

use crate::tiles::{OccImage, TermTile, TiledImage};

/// What one particle was last scored with: its `cpf` aux data (see the
/// module docs). Make them with [`DepthModel::initial_aux`].
#[derive(Debug)]
pub struct ParticleCache {
    pub(super) isos: Vec<Isometry3<f64>>,
    /// Each object projected for drawing at its cached pose.
    pub(super) boxes: Vec<PreparedBox>,
    pub(super) rects: Vec<Option<PixelRect>>,
    /// Per-pixel log term and the rendered depth it was computed for
    /// (incremental scoring only; empty otherwise).
    pub(super) pix: TiledImage<TermTile>,
    /// Per-pixel occlusion probability, tiled copy-on-write, predicted
    /// lazily (see [`crate::tiles`]).
    pub(super) occ: OccImage,
    pub(super) loglik: f64,
    /// Occlusion epoch (frame) the terms and `loglik` were computed in.
    pub(super) scored_epoch: u32,
    /// Whether `isos`/`pix`/`loglik` describe a scored state.
    pub(super) scored: bool,
    /// The particle's caches of the model's finer views (one per view, in
    /// the model's order; empty when it has none), valid for the views of
    /// frame `views_frame` only: views are placed anew every frame.
    pub(super) views: Vec<ParticleCache>,
    /// The model's views' frame the caches in `views` belong to.
    pub(super) views_frame: u64,
}

impl Clone for ParticleCache {
    fn clone(&self) -> Self {
        ParticleCache {
            isos: self.isos.clone(),
            boxes: self.boxes.clone(),
            rects: self.rects.clone(),
            pix: self.pix.clone(),
            occ: self.occ.clone(),
            loglik: self.loglik,
            scored_epoch: self.scored_epoch,
            scored: self.scored,
            views: self.views.clone(),
            views_frame: self.views_frame,
        }
    }

    /// Reuses `self`'s allocations (resampling copies caches into slots
    /// that already hold one).
    fn clone_from(&mut self, src: &Self) {
        self.isos.clone_from(&src.isos);
        self.boxes.clone_from(&src.boxes);
        self.rects.clone_from(&src.rects);
        self.pix.clone_from(&src.pix);
        self.occ.clone_from(&src.occ);
        self.loglik = src.loglik;
        self.scored_epoch = src.scored_epoch;
        self.scored = src.scored;
        self.views.clone_from(&src.views);
        self.views_frame = src.views_frame;
    }
}

/// The pixels an incremental evaluation re-scores: row-major index, offset
/// in its cache tile, new rendered depth, occlusion prior, old term and
/// (after scoring) new term; the runs of the list that lie in one tile
/// (`(tile, start, end)`: one row segment's changed pixels), and the tiles
/// those runs lie in, each once.
#[derive(Debug, Default)]
pub(super) struct Changed {
    pub(super) idx: Vec<u32>,
    pub(super) off: Vec<u16>,
    pub(super) depth: Vec<f32>,
    pub(super) occ: Vec<f32>,
    pub(super) old: Vec<f32>,
    pub(super) term: Vec<f32>,
    pub(super) runs: Vec<(u32, u32, u32)>,
    pub(super) tiles: Vec<u32>,
}

/// Pixels compared at once when looking for changed ones.
pub(super) const SKIP: usize = 8;

// Offsets inside a tile are stored as `u16`.
const _: () = assert!(crate::tiles::TILE_LEN <= 1 << 16);

impl Changed {
    /// Makes every per-pixel buffer at least `n` long (contents
    /// unspecified) and empties the runs and tiles.
    pub(super) fn reset(&mut self, n: usize) {
        if self.idx.len() < n {
            self.idx.resize(n, 0);
            self.off.resize(n, 0);
            self.depth.resize(n, 0.0);
            self.occ.resize(n, 0.0);
            self.old.resize(n, 0.0);
            self.term.resize(n, 0.0);
        }
        self.runs.clear();
        self.tiles.clear();
    }
}
