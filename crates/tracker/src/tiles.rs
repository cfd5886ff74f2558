//! Per-pixel particle images stored as copy-on-write tiles: [`TiledImage`]
//! (log terms with rendered depths, [`TermTile`]) and [`OccImage`], the occlusion
//! probabilities with the occlusion chain's prediction applied lazily, tile
//! by tile, when a tile is next used (see [`OccChain`]).
//!
//! Resampling duplicates many particles per frame; with tiles a duplicate
//! copies tile pointers and a later write copies only the tiles it changes.
//! Lazy prediction means a frame touches only the tiles near the boxes: the
//! eager form (every pixel of every particle once per frame, and a copy of
//! every shared occlusion image) was a full-image pass per particle.

use std::sync::Arc;

/// Width of a cache tile, pixels.
pub(crate) const TILE_W: usize = 64;
/// Height of a cache tile, pixels.
pub(crate) const TILE_H: usize = 16;
/// Pixels in a cache tile.
pub(crate) const TILE_LEN: usize = TILE_W * TILE_H;
/// One tile of an `f32` image, row-major.
pub(crate) type Tile = [f32; TILE_LEN];

/// One tile of a particle's log terms and the rendered depths they were
/// computed for, kept together: read together, written together, and
/// copied with one allocation and one reference count.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TermTile {
    /// Per-pixel log term.
    pub(crate) term: Tile,
    /// Per-pixel rendered depth.
    pub(crate) depth: Tile,
}

/// A per-pixel image stored as 64×16 tiles (`T`: one tile's pixels), each
/// shared copy-on-write: duplicating a particle's cache copies tile
/// pointers, and a later write copies only the tiles it changes
/// (resampling duplicates many particles per frame, and a full-image copy
/// each is what dominated at 320×240).
///
/// A tile never written holds the image's initial value and is stored as
/// no pointer at all (`None`, read through the one `fill` tile), so that
/// duplicating a cache touches no reference count for the background: most
/// of an image is background, and those counts, on one tile shared by
/// every particle of both threads, were most of the duplication's cost.
#[derive(Debug)]
pub(crate) struct TiledImage<T = Tile> {
    pub(crate) tiles_x: usize,
    tiles: Vec<Option<Arc<T>>>,
    fill: Arc<T>,
}

impl<T> Clone for TiledImage<T> {
    fn clone(&self) -> Self {
        TiledImage {
            tiles_x: self.tiles_x,
            tiles: self.tiles.clone(),
            fill: self.fill.clone(),
        }
    }

    /// Reuses `self`'s tile-pointer vector (resampling copies caches into
    /// slots that already hold one), and leaves alone the tiles `self`
    /// already shares with `src`: particles of one ancestry share most
    /// tiles, and re-pointing those would touch two reference counts each.
    fn clone_from(&mut self, src: &Self) {
        self.tiles_x = src.tiles_x;
        if self.tiles.len() == src.tiles.len() {
            for (d, s) in self.tiles.iter_mut().zip(&src.tiles) {
                let same = match (&*d, s) {
                    (Some(a), Some(b)) => Arc::ptr_eq(a, b),
                    (None, None) => true,
                    _ => false,
                };
                if !same {
                    d.clone_from(s);
                }
            }
        } else {
            self.tiles.clone_from(&src.tiles);
        }
        if !Arc::ptr_eq(&self.fill, &src.fill) {
            self.fill = src.fill.clone();
        }
    }
}

/// Calls `f(tile, offset, x_first, x_last)` for the pieces of row `y`,
/// columns `x0..=x1`, split at tile boundaries, left to right; `offset` is
/// the index of `(x_first, y)` inside tile `tile` of an image `tiles_x`
/// tiles wide.
#[inline(always)]
pub(crate) fn row_segments(
    tiles_x: usize,
    y: usize,
    x0: usize,
    x1: usize,
    mut f: impl FnMut(usize, usize, usize, usize),
) {
    let ty = y / TILE_H;
    let ry = (y % TILE_H) * TILE_W;
    let mut x = x0;
    while x <= x1 {
        let tx = x / TILE_W;
        let last = x1.min(tx * TILE_W + TILE_W - 1);
        f(ty * tiles_x + tx, ry + x % TILE_W, x, last);
        x = last + 1;
    }
}

impl<T: Clone> TiledImage<T> {
    /// A `width × height` image whose every tile is `fill`.
    pub(crate) fn new(width: usize, height: usize, fill: T) -> Self {
        let tiles_x = width.div_ceil(TILE_W);
        TiledImage {
            tiles_x,
            tiles: vec![None; tiles_x * height.div_ceil(TILE_H)],
            fill: Arc::new(fill),
        }
    }

    /// Number of tiles.
    pub(crate) fn len(&self) -> usize {
        self.tiles.len()
    }

    /// Tile `k`, read-only.
    #[inline(always)]
    pub(crate) fn tile(&self, k: usize) -> &T {
        self.tiles[k].as_deref().unwrap_or(&self.fill)
    }

    /// Tile `k`, writable (copied first if shared or never written).
    #[inline(always)]
    pub(crate) fn tile_mut(&mut self, k: usize) -> &mut T {
        match &mut self.tiles[k] {
            Some(t) => Arc::make_mut(t),
            slot => Arc::make_mut(slot.insert(Arc::new((*self.fill).clone()))),
        }
    }
}

/// The occlusion chain's per-frame predictions, in the order the frames
/// were seen: frame (epoch) `e ≥ 1` maps the posterior of epoch `e − 1` to
/// its prior by `o ↦ a + (b − a)·o` with `(a, b) = transitions[e − 1]`
/// (`a = p(occ | vis)`, `b = p(occ | occ)` over that frame's interval).
/// Epoch 0 is the initial occlusion.
#[derive(Debug, Clone, Default)]
pub(crate) struct OccChain {
    transitions: Vec<(f32, f32)>,
}

impl OccChain {
    /// The current epoch (0 before the first frame).
    pub(crate) fn epoch(&self) -> u32 {
        self.transitions.len() as u32
    }

    /// Starts a new epoch whose prediction is `transition`.
    pub(crate) fn push(&mut self, transition: (f32, f32)) {
        self.transitions.push(transition);
    }

    /// The prediction into epoch `e ≥ 1`.
    fn prediction_into(&self, e: u32) -> (f32, f32) {
        self.transitions[e as usize - 1]
    }
}

/// Applies `o ↦ a + (b − a)·o` (the eager prediction's exact expression,
/// so that lazy and eager give the same bits).
#[inline(always)]
pub(crate) fn predict(a: f32, b: f32, o: f32) -> f32 {
    a + (b - a) * o
}

/// A particle's per-pixel occlusion probabilities: a [`TiledImage`] whose
/// tiles each record the epoch `s` they hold the posterior of. A tile not
/// observed since (no box of the particle rendered there) has, at epoch
/// `s + k`, the posterior of `s` predicted `k` times; that is applied when
/// the tile is next used, not every frame.
#[derive(Debug)]
pub(crate) struct OccImage {
    img: TiledImage,
    stamp: Vec<u32>,
    width: usize,
    height: usize,
}

impl Clone for OccImage {
    fn clone(&self) -> Self {
        OccImage {
            img: self.img.clone(),
            stamp: self.stamp.clone(),
            width: self.width,
            height: self.height,
        }
    }

    /// Reuses `self`'s allocations.
    fn clone_from(&mut self, src: &Self) {
        self.img.clone_from(&src.img);
        self.stamp.clone_from(&src.stamp);
        self.width = src.width;
        self.height = src.height;
    }
}

impl OccImage {
    /// A `width × height` image of `value`, the posterior of epoch 0.
    pub(crate) fn new(width: usize, height: usize, value: f32) -> Self {
        let img = TiledImage::new(width, height, [value; TILE_LEN]);
        let stamp = vec![0; img.len()];
        OccImage {
            img,
            stamp,
            width,
            height,
        }
    }

    /// Tiles per image row.
    pub(crate) fn tiles_x(&self) -> usize {
        self.img.tiles_x
    }

    /// Brings tile `k` forward to epoch `to` by prediction alone (a no-op
    /// when it is there already).
    fn advance(&mut self, k: usize, to: u32, chain: &OccChain) {
        let from = self.stamp[k];
        if from >= to {
            return;
        }
        let tile = self.img.tile_mut(k);
        for e in from + 1..=to {
            let (a, b) = chain.prediction_into(e);
            for o in tile.iter_mut() {
                *o = predict(a, b, *o);
            }
        }
        self.stamp[k] = to;
    }

    /// Tile `k` for reading the current epoch's prior, and the prediction
    /// `(a, b)` to apply to its values on the fly ([`predict`]; the
    /// identity `(0, 1)` when the tile already holds this epoch's
    /// posterior). A tile more than one epoch behind is brought forward
    /// first (copied if shared).
    #[inline]
    pub(crate) fn prior_tile(&mut self, k: usize, chain: &OccChain) -> (&Tile, f32, f32) {
        let now = chain.epoch();
        let (a, b) = if self.stamp[k] >= now {
            (0.0, 1.0)
        } else {
            self.advance(k, now - 1, chain);
            chain.prediction_into(now)
        };
        (self.img.tile(k), a, b)
    }

    /// Tile `k` holding the current epoch's prior at every pixel, writable,
    /// for the posterior update; stamped with the current epoch (so the
    /// caller must replace, at the pixels it observes, prior by posterior
    /// before the next epoch). Applying it twice in one epoch is harmless.
    #[inline]
    pub(crate) fn posterior_tile(&mut self, k: usize, chain: &OccChain) -> &mut Tile {
        self.advance(k, chain.epoch(), chain);
        self.img.tile_mut(k)
    }

    /// Brings every tile to the current epoch.
    pub(crate) fn advance_all(&mut self, chain: &OccChain) {
        for k in 0..self.stamp.len() {
            self.advance(k, chain.epoch(), chain);
        }
    }

    /// A `width × height` image holding `values` (row-major) as the
    /// posterior of epoch 0.
    ///
    /// # Panics
    /// If `values` is not `width × height` long.
    pub(crate) fn from_values(width: usize, height: usize, values: &[f32]) -> Self {
        assert_eq!(values.len(), width * height, "occlusion image size");
        let mut occ = OccImage::new(width, height, 0.0);
        for y in 0..height {
            row_segments(
                occ.img.tiles_x,
                y,
                0,
                width.saturating_sub(1),
                |k, off, a, b| {
                    occ.img.tile_mut(k)[off..=off + (b - a)]
                        .copy_from_slice(&values[y * width + a..=y * width + b]);
                },
            );
        }
        occ
    }

    /// Pixel `i`'s (row-major) posterior of epoch `to`, predicted from
    /// its tile's epoch without changing the image (its stored value when
    /// the tile is at `to` or later).
    pub(crate) fn value_at(&self, i: usize, to: u32, chain: &OccChain) -> f32 {
        let (x, y) = (i % self.width, i / self.width);
        let k = (y / TILE_H) * self.img.tiles_x + x / TILE_W;
        let mut o = self.img.tile(k)[(y % TILE_H) * TILE_W + x % TILE_W];
        for e in self.stamp[k] + 1..=to {
            let (a, b) = chain.prediction_into(e);
            o = predict(a, b, o);
        }
        o
    }

    /// The stored values, row-major (as of each tile's own epoch: call
    /// [`Self::advance_all`] first for the current one).
    pub(crate) fn to_vec(&self) -> Vec<f32> {
        let mut out = vec![0.0; self.width * self.height];
        if self.width == 0 {
            return out;
        }
        for y in 0..self.height {
            row_segments(self.img.tiles_x, y, 0, self.width - 1, |k, off, a, b| {
                out[y * self.width + a..=y * self.width + b]
                    .copy_from_slice(&self.img.tile(k)[off..=off + (b - a)]);
            });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_each_pixel_once_and_copy_on_write() {
        let (w, h) = (150, 37);
        let mut img = TiledImage::new(w, h, [0.0; TILE_LEN]);
        let mut seen = vec![0u32; w * h];
        for y in 0..h {
            row_segments(img.tiles_x, y, 3, 141, |k, off, a, b| {
                assert!(off + (b - a) < TILE_LEN && b >= a);
                for (j, x) in (a..=b).enumerate() {
                    seen[y * w + x] += 1;
                    img.tile_mut(k)[off + j] = (y * w + x) as f32;
                }
            });
        }
        for y in 0..h {
            for x in 0..w {
                assert_eq!(seen[y * w + x], u32::from((3..=141).contains(&x)));
            }
        }
        // A copy shares every tile; writing one tile copies only that one.
        let mut dup = img.clone();
        row_segments(dup.tiles_x, 20, 100, 100, |k, off, _, _| {
            dup.tile_mut(k)[off] = -1.0;
        });
        let shared = (0..img.len())
            .filter(|&k| std::ptr::eq(img.tile(k), dup.tile(k)))
            .count();
        assert_eq!(shared, img.len() - 1);
        row_segments(img.tiles_x, 20, 100, 100, |k, off, _, _| {
            assert_eq!(img.tile(k)[off], (20 * w + 100) as f32);
            assert_eq!(dup.tile(k)[off], -1.0);
        });
    }

    /// Eager reference: every pixel predicted every epoch, posterior-like
    /// updates (here: halving) at the observed pixels.
    #[test]
    fn lazy_prediction_equals_eager_prediction() {
        let (w, h) = (150, 37);
        let mut chain = OccChain::default();
        let mut lazy = OccImage::new(w, h, 0.1);
        let mut eager = vec![0.1f32; w * h];
        // Observed rectangles per epoch: some tiles skip several epochs.
        let rects = [
            (0, 0, 20, 10),
            (100, 20, 149, 36),
            (10, 5, 30, 15),
            (0, 0, 0, 0),
            (60, 18, 140, 30),
            (0, 0, 149, 36),
        ];
        for (e, &(x0, y0, x1, y1)) in rects.iter().enumerate() {
            let t = (0.01 + 0.01 * e as f32, 0.7 + 0.05 * e as f32);
            chain.push(t);
            for o in eager.iter_mut() {
                *o = predict(t.0, t.1, *o);
            }
            for y in y0..=y1 {
                for x in x0..=x1 {
                    eager[y * w + x] *= 0.5;
                }
            }
            // Lazy: read the prior (as scoring does), then the posterior.
            for y in y0..=y1 {
                row_segments(lazy.tiles_x(), y, x0, x1, |k, off, a, b| {
                    let (tile, pa, pb) = lazy.prior_tile(k, &chain);
                    for j in 0..=(b - a) {
                        let prior = predict(pa, pb, tile[off + j]);
                        let want = eager[y * w + a + j] / 0.5;
                        assert_eq!(prior.to_bits(), want.to_bits(), "epoch {e}");
                    }
                });
                row_segments(lazy.tiles_x(), y, x0, x1, |k, off, a, b| {
                    for o in &mut lazy.posterior_tile(k, &chain)[off..=off + (b - a)] {
                        *o *= 0.5;
                    }
                });
            }
            let mut now = lazy.clone();
            now.advance_all(&chain);
            let got = now.to_vec();
            for (i, (g, want)) in got.iter().zip(&eager).enumerate() {
                assert_eq!(g.to_bits(), want.to_bits(), "epoch {e}, pixel {i}");
            }
        }
    }
}
