//! The multi-box tracking model as a [`cpf::Model`]: process model, pixel
//! likelihood with per-particle occlusion, and the incremental evaluation.
//!
//! The model is generic over the scene's [`Kinematics`]: what a particle is
//! and how it moves. `DepthModel` (= `DepthModel<FreeBoxes>`) tracks free
//! boxes as described below; `DepthModel<`[`crate::articulated::Articulated`]`>`
//! tracks robots by their joints, with everything from the pixel likelihood
//! down shared: the scoring sees only each particle's box poses
//! ([`PosedBoxes`]), and a block's moved boxes are those whose pose changed.
//!
//! # State and noise
//! For free boxes a particle is a [`RigidState`]: one [`BodyState`] (pose and velocity)
//! per box. The noise vector has 6 coordinates per box (x, y, z, rx, ry,
//! rz), object after object, so per-coordinate CPF blocks are
//! `Blocks::per_coordinate(6·n)` and per-object blocks `Blocks::grouped(6·n, 6)`.
//!
//! # Scoring paths
//! A model is built for one [`Scoring`] path, chosen once: incremental CPU
//! (the default), full CPU (the reference), or a batch renderer (every
//! particle's whole image in one call per block, normally wgpu; see
//! [`crate::batch`]). All three keep the same per-particle cache and the
//! same occlusion prediction; the batch path differs from the full one only
//! in who renders the depth. The incremental likelihood runs on the CPU
//! rasteriser only, so a batch renderer with it cannot be asked for.
//!
//! # Per-particle caches
//! Each particle's [`ParticleCache`] is its `cpf` aux data: the filter
//! carries it through resampling, moving it to the parent's first child and
//! cloning it only for the further duplicates. A cache holds the poses and
//! footprint rectangles the particle was last scored with, its per-pixel
//! log terms and the rendered depths they were computed for, its per-pixel
//! occlusion probabilities and its total log-likelihood. Terms with their
//! depths (one tile holds both) and occlusion probabilities are stored as
//! 64×16-pixel tiles shared copy-on-write (the `tiles` module), so a clone is
//! a copy of tile pointers (none for tiles never written) and a later
//! write copies only the tiles it changes.
//!
//! # Incremental evaluation ([`Scoring::Incremental`], the default)
//! A CPF block after the first one changes one object. The model finds the
//! objects whose pose differs from the cached one, takes the rectangle
//! `old ∪ new` footprint of each, re-renders that rectangle with every object
//! whose footprint overlaps it, and re-scores only its pixels:
//! `L_new = L_cached + Σ (new term − old term)` over the pixels whose
//! rendered depth changed (f64 sums of f32 terms). A pixel whose rendered depth did not change keeps its cached term
//! (same depth, observation and occlusion give the same term), so only the
//! pixels the moved object covered or now covers are re-scored, and tiles
//! with no such pixel are not copied. After the last block the occlusion
//! posterior reuses the cached depths instead of re-rendering. The first
//! block of a frame (every object moved with its velocity, and the
//! observation changed) re-renders and re-scores the row spans of the union
//! of every object's old and new footprints (the `spans` module); nothing
//! outside them holds a rendered pixel. Each object's projection is cached
//! per pose ([`depth_render::PreparedBox`]), so redrawing the unmoved
//! neighbours inside a moved object's rectangle skips it.
//! [`Scoring::Full`] renders and scores everything at every call (the
//! reference; a test checks both agree).
//!
//! # Occlusion
//! Each frame ([`DepthModel::begin_frame`], once before every filter step),
//! each particle's occlusion probabilities are propagated through the
//! two-state chain for the frame interval (the prior), and
//! after the last block ([`cpf::Model::end_frame`]) replaced by the
//! posterior `p_o·o / (p_v(1−o) + p_o·o)` at the pixels the particle renders.
//! The prediction is applied lazily, per tile, when a tile is next read or
//! updated (`tiles::OccImage`), with the same f32 arithmetic as
//! predicting every pixel every frame, so the result is the same to the bit
//! while a frame touches only the tiles near the boxes.

use std::cell::RefCell;
use std::sync::Arc;

use cpf::{Batch, BoxError, Model};
use depth_render::pose::RenderPose;
use depth_render::raster::{PreparedBox, Rasterizer};
use depth_render::rect::PixelRect;
use depth_render::{Camera, NO_SURFACE, Shape};
use nalgebra::{Isometry3, Vector3};

use crate::batch::BatchRender;
use crate::kinematics::{FreeBoxes, Kinematics, PosedBoxes};
use crate::likelihood::{FrameTerms, SUM_LANES, TermTables};
use crate::spans::{Span, union_spans};
use crate::team::Team;
use crate::tiles::{OccChain, OccImage, TILE_LEN, TermTile, TiledImage, predict, row_segments};
use scoring::{Batched, Full, Incremental, ScoringPath};

mod cache;
mod scoring;
mod settings;

mod views;

pub use crate::rigid_state::RigidState;
pub use cache::ParticleCache;
use cache::{Changed, SKIP};
pub use settings::{ModelConfig, ModelError, ModelSettings, Scoring};
use views::View;
pub use views::ViewSpec;

thread_local! {
    /// Per-thread depth scratch image (reused, never shrunk).
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
    /// Per-thread list of changed pixels (reused, never shrunk).
    static CHANGED: RefCell<Changed> = RefCell::new(Changed::default());
    /// Per-thread footprint list and row spans (reused, never shrunk).
    static SPANS: RefCell<(Vec<PixelRect>, Vec<Span>)> = const { RefCell::new((Vec::new(), Vec::new())) };
    /// Per-thread row of terms and of occlusion priors (reused, never shrunk).
    static ROW: RefCell<(Vec<f32>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// The tracking model (see the module docs), for the scene kinematics `K`:
/// free boxes by default, or kinematic trees
/// ([`crate::articulated::Articulated`]).
pub struct DepthModel<K: Kinematics = FreeBoxes> {
    shapes: Vec<Shape>,
    halves: Vec<Vector3<f64>>,
    raster: Rasterizer,
    width: usize,
    height: usize,
    config: ModelConfig,
    tables: TermTables,
    /// State layout and process model.
    kin: K,
    /// (p(occ | vis), p(occ | occ)) over the current frame interval.
    occ_transition: (f32, f32),
    /// One occlusion prediction per frame begun: the caches' tiles catch
    /// up with it lazily.
    chain: OccChain,
    /// How the particles are scored ([`scoring`]).
    path: Box<dyn ScoringPath<K>>,
    /// Threads that score particles (as many as the rayon pool has; a
    /// model's finer views share it).
    team: Arc<Team>,
    /// Parts of the image scored at a finer resolution as well (set each
    /// frame, [`DepthModel::set_views`]; none by default).
    views: Vec<View<K>>,
    /// Counts the calls of [`DepthModel::set_views`]: the particles' view
    /// caches of an older count are stale.
    views_frame: u64,
}

impl DepthModel {
    /// A model for boxes `shapes` seen by `camera` (already downsampled),
    /// scored along `scoring`. Make the particles' aux data with
    /// [`DepthModel::initial_aux`], and call [`DepthModel::begin_frame`]
    /// before each filter step.
    pub fn new(
        shapes: &[Shape],
        camera: &Camera,
        config: ModelConfig,
        scoring: Scoring,
    ) -> Result<Self, ModelError> {
        config.validate()?;
        Self::build(
            shapes,
            camera,
            config,
            scoring,
            FreeBoxes::new(shapes.len(), config.process),
        )
    }
}

impl<K: Kinematics> DepthModel<K> {
    /// A model drawing `shapes` (one per box of a state, in
    /// [`PosedBoxes`] order) whose states move by `kin`.
    pub(crate) fn build(
        shapes: &[Shape],
        camera: &Camera,
        config: ModelConfig,
        scoring: Scoring,
        kin: K,
    ) -> Result<Self, ModelError> {
        config.validate()?;
        for (i, s) in shapes.iter().enumerate() {
            s.validate(&format!("objects[{i}].shape"))?;
        }
        if shapes.is_empty() {
            return Err(ModelError::Mismatch("there are no objects to track".into()));
        }
        let raster = Rasterizer::new(camera)?;
        let path: Box<dyn ScoringPath<K>> = match scoring {
            Scoring::Incremental => Box::new(Incremental),
            Scoring::Full => Box::new(Full),
            Scoring::Batch(r) => Box::new(Batched(BatchRender::new(r, camera, shapes)?)),
        };
        let (a, b) = config.occlusion.transition(config.process.nominal_dt);
        Ok(DepthModel {
            shapes: shapes.to_vec(),
            halves: shapes.iter().map(|s| s.half_extents()).collect(),
            raster,
            width: camera.width as usize,
            height: camera.height as usize,
            config,
            tables: TermTables::new(&config.pixel),
            kin,
            occ_transition: (a as f32, b as f32),
            chain: OccChain::default(),
            path,
            team: Arc::new(Team::like_rayon()),
            views: Vec::new(),
            views_frame: 0,
        })
    }

    /// What renders the likelihood's depth images: `"cpu rasteriser"`, or
    /// the batch renderer's backend and adapter.
    pub fn renderer_info(&self) -> String {
        self.path.info()
    }

    /// Whether the model scores incrementally.
    pub fn is_incremental(&self) -> bool {
        self.path.incremental()
    }

    /// The aux data of `n` particles: caches that have scored nothing,
    /// whose occlusion probabilities are `config.occlusion.initial`.
    pub fn initial_aux(&self, n: usize) -> Vec<ParticleCache> {
        let (w, h) = (self.width, self.height);
        let cache = ParticleCache {
            isos: Vec::new(),
            boxes: Vec::new(),
            rects: Vec::new(),
            pix: TiledImage::new(
                if self.is_incremental() { w } else { 0 },
                h,
                TermTile {
                    term: [0.0; TILE_LEN],
                    depth: [NO_SURFACE; TILE_LEN],
                },
            ),
            occ: OccImage::new(w, h, self.config.occlusion.initial as f32),
            loglik: 0.0,
            scored_epoch: 0,
            scored: false,
            views: Vec::new(),
            views_frame: 0,
        };
        vec![cache; n]
    }

    /// Begins a frame `dt` seconds after the previous one (call it once
    /// before every filter step): sets the process coefficients and the
    /// occlusion transition, and starts the frame's occlusion prediction.
    pub fn begin_frame(&mut self, dt: f64) {
        self.kin.set_interval(dt);
        let (a, b) = self.config.occlusion.transition(dt);
        self.occ_transition = (a as f32, b as f32);
        self.chain.push(self.occ_transition);
    }

    /// The boxes.
    pub fn shapes(&self) -> &[Shape] {
        &self.shapes
    }

    /// The scene's kinematics (state layout and process model).
    pub fn kinematics(&self) -> &K {
        &self.kin
    }

    /// The configuration.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Prepares one observed (downsampled) depth image for scoring (on the
    /// model's threads).
    pub fn observe(&self, depth: &[f32]) -> Result<FrameTerms, ModelError> {
        if depth.len() != self.width * self.height {
            return Err(ModelError::Mismatch(format!(
                "observation has {} pixels, the {}×{} camera needs {}",
                depth.len(),
                self.width,
                self.height,
                self.width * self.height
            )));
        }
        Ok(FrameTerms::new_on(
            &self.config.pixel,
            &self.tables,
            self.width,
            self.height,
            depth,
            &self.team,
        ))
    }

    /// The per-pixel occlusion probabilities of a particle's `cache`,
    /// row-major, as of the current frame (the posterior after
    /// [`cpf::Model::end_frame`]).
    pub fn occlusion(&self, cache: &ParticleCache) -> Vec<f32> {
        let mut occ = cache.occ.clone();
        occ.advance_all(&self.chain);
        occ.to_vec()
    }

    /// Renders `poses` (full image) into `depth`.
    pub fn render(&self, poses: &[Isometry3<f64>], depth: &mut [f32]) -> Result<(), ModelError> {
        self.raster.render(&self.shapes, poses, depth)?;
        Ok(())
    }

    /// Runs `out[i] = f(i, &mut caches[i])` for every particle in parallel
    /// on the model's [`Team`].
    fn for_each_particle<F>(&self, caches: &mut [ParticleCache], out: &mut [f64], f: F)
    where
        F: Fn(usize, &mut ParticleCache) -> f64 + Sync,
    {
        let mut jobs: Vec<(&mut ParticleCache, &mut f64)> = caches.iter_mut().zip(out).collect();
        self.team
            .for_each_mut(&mut jobs, |i, (cache, r)| **r = f(i, cache));
    }

    fn set_poses(&self, cache: &mut ParticleCache, state: &K::State) {
        let n = self.shapes.len();
        cache.isos.clear();
        cache.boxes.clear();
        cache.rects.clear();
        for i in 0..n {
            let iso = *state.box_pose(i);
            let (r, b) = self.place(i, &iso);
            cache.isos.push(iso);
            cache.rects.push(r);
            cache.boxes.push(b);
        }
    }

    /// Object `i` at `iso`: its footprint and, when it has one, the box
    /// projected for drawing.
    fn place(&self, i: usize, iso: &Isometry3<f64>) -> (Option<PixelRect>, PreparedBox) {
        self.raster
            .place_box_matrix(&self.halves[i], &iso.pose_matrix())
    }

    /// Draws every cached object whose footprint overlaps `rect` into
    /// `depth` (cleared in `rect` first).
    fn render_rect(&self, cache: &ParticleCache, rect: PixelRect, depth: &mut [f32]) {
        self.raster.clear(rect, depth);
        for k in 0..self.shapes.len() {
            if let Some(r) = cache.rects[k]
                && r.overlaps(&rect)
            {
                self.raster.draw_prepared(&cache.boxes[k], rect, depth);
            }
        }
    }

    /// Renders the cached objects at the pixels of `spans` (which must
    /// cover their footprints), clearing those pixels first; `depth` is
    /// sized to the image if it is not.
    fn render_spans(&self, cache: &ParticleCache, spans: &[Span], depth: &mut Vec<f32>) {
        let w = self.width;
        depth.resize(w * self.height, NO_SURFACE);
        for sp in spans {
            depth[sp.y * w + sp.x0..=sp.y * w + sp.x1].fill(NO_SURFACE);
        }
        for (b, r) in cache.boxes.iter().zip(&cache.rects) {
            if let Some(r) = r {
                self.raster.draw_prepared(b, *r, depth);
            }
        }
    }

    /// The bounding rectangle of every object's footprint.
    fn all_rect(cache: &ParticleCache) -> Option<PixelRect> {
        cache
            .rects
            .iter()
            .fold(None, |acc, r| PixelRect::union_opt(acc, *r))
    }

    /// The occlusion prior of pixels `x0..=x1` of row `y` into `out`
    /// (lazily predicted, see [`crate::tiles`]).
    fn prior_row(
        occ: &mut OccImage,
        chain: &OccChain,
        y: usize,
        x0: usize,
        x1: usize,
        out: &mut [f32],
    ) {
        row_segments(occ.tiles_x(), y, x0, x1, |k, off, a, b| {
            let (ot, pa, pb) = occ.prior_tile(k, chain);
            for (dst, &o) in out[a - x0..=b - x0].iter_mut().zip(&ot[off..]) {
                *dst = predict(pa, pb, o);
            }
        });
    }

    /// Caches the poses of `state` and marks the cache scored in this epoch.
    fn begin_scoring(&self, cache: &mut ParticleCache, state: &K::State, chain: &OccChain) {
        self.set_poses(cache, state);
        cache.scored_epoch = chain.epoch();
        cache.scored = true;
    }

    /// Full render and score of `state` over the bounding rectangle of every
    /// object ([`Scoring::Full`], the reference). `rendered` is the
    /// particle's whole image when a batch renderer drew it
    /// ([`Scoring::Batch`]); otherwise the rectangle is drawn here.
    fn score_full(
        &self,
        cache: &mut ParticleCache,
        state: &K::State,
        obs: &FrameTerms,
        chain: &OccChain,
        rendered: Option<&[f32]>,
    ) -> f64 {
        self.begin_scoring(cache, state, chain);
        let Some(rect) = Self::all_rect(cache) else {
            cache.loglik = 0.0;
            return 0.0;
        };
        let total = SCRATCH.with(|s| {
            ROW.with(|r| {
                let mut scratch = s.borrow_mut();
                let depth: &[f32] = match rendered {
                    Some(d) => d,
                    None => {
                        scratch.resize(self.width * self.height, NO_SURFACE);
                        self.render_rect(cache, rect, &mut scratch);
                        &scratch
                    }
                };
                let (row_terms, row_occ) = &mut *r.borrow_mut();
                let (x0, x1) = (rect.x0 as usize, rect.x1 as usize);
                row_terms.resize(x1 - x0 + 1, 0.0);
                row_occ.resize(x1 - x0 + 1, 0.0);
                let mut total = 0.0f64;
                for row in rect.y0 as usize..=rect.y1 as usize {
                    Self::prior_row(&mut cache.occ, chain, row, x0, x1, row_occ);
                    let (lo, hi) = (row * self.width + x0, row * self.width + x1 + 1);
                    total += obs.log_terms_row(lo, &depth[lo..hi], row_occ, row_terms);
                }
                total
            })
        });
        cache.loglik = total;
        total
    }

    /// The first evaluation of a frame in incremental scoring: every object
    /// may have moved, and the observation and occlusion prior changed, so
    /// every pixel an object covered or now covers is re-rendered and
    /// re-scored, visiting the row spans of the union of the old and new
    /// footprints (the `spans` module) rather than their bounding rectangle.
    /// Every other pixel stays empty (no surface, term 0). Stores terms and
    /// depths for the later blocks.
    fn score_first(
        &self,
        cache: &mut ParticleCache,
        state: &K::State,
        obs: &FrameTerms,
        chain: &OccChain,
    ) -> f64 {
        let w = self.width;
        let total = SCRATCH.with(|s| {
            ROW.with(|r| {
                SPANS.with(|sp| {
                    // The old footprints (where the cached render has pixels),
                    // then the new ones.
                    let (rects, spans) = &mut *sp.borrow_mut();
                    rects.clear();
                    rects.extend(cache.rects.iter().flatten());
                    self.begin_scoring(cache, state, chain);
                    rects.extend(cache.rects.iter().flatten());
                    union_spans(rects, spans);
                    let mut depth = s.borrow_mut();
                    self.render_spans(cache, spans, &mut depth);
                    let (row_terms, row_occ) = &mut *r.borrow_mut();
                    let pix = &mut cache.pix;
                    let mut total = 0.0f64;
                    for sp in spans.iter() {
                        let (x0, x1) = (sp.x0, sp.x1);
                        let n = x1 - x0 + 1;
                        if row_terms.len() < n {
                            row_terms.resize(n, 0.0);
                            row_occ.resize(n, 0.0);
                        }
                        let (rt, ro) = (&mut row_terms[..n], &mut row_occ[..n]);
                        Self::prior_row(&mut cache.occ, chain, sp.y, x0, x1, ro);
                        let base = sp.y * w;
                        let d = &depth[base + x0..=base + x1];
                        total += obs.log_terms_row(base + x0, d, ro, rt);
                        row_segments(pix.tiles_x, sp.y, x0, x1, |k, off, a, b| {
                            let m = b - a + 1;
                            let t = pix.tile_mut(k);
                            t.term[off..off + m].copy_from_slice(&rt[a - x0..=b - x0]);
                            t.depth[off..off + m].copy_from_slice(&d[a - x0..=b - x0]);
                        });
                    }
                    total
                })
            })
        });
        cache.loglik = total;
        total
    }

    /// Incremental score: re-render and re-score only the rectangles of the
    /// objects whose pose changed since the cached evaluation.
    fn score_incremental(
        &self,
        cache: &mut ParticleCache,
        state: &K::State,
        obs: &FrameTerms,
        chain: &OccChain,
    ) -> f64 {
        let mut dirty: Option<PixelRect> = None;
        for i in 0..self.shapes.len() {
            let iso = *state.box_pose(i);
            if iso == cache.isos[i] {
                continue;
            }
            let (r, b) = self.place(i, &iso);
            dirty = PixelRect::union_opt(dirty, PixelRect::union_opt(cache.rects[i], r));
            cache.isos[i] = iso;
            cache.boxes[i] = b;
            cache.rects[i] = r;
        }
        let Some(rect) = dirty else {
            return cache.loglik;
        };
        let delta = SCRATCH.with(|s| {
            CHANGED.with(|c| {
                let mut depth = s.borrow_mut();
                depth.resize(self.width * self.height, NO_SURFACE);
                self.render_rect(cache, rect, &mut depth);
                let mut changed = c.borrow_mut();
                self.rescore_changed(cache, rect, &depth, obs, chain, &mut changed)
            })
        });
        cache.loglik += delta;
        cache.loglik
    }

    /// Re-scores the pixels of `rect` whose rendered depth (`depth`, the
    /// fresh render) differs from the cached one and stores their new terms
    /// and depths; returns Σ (new − old term). Same depth, observation and
    /// occlusion give the same term, so other pixels keep theirs (and tiles
    /// without a changed pixel stay shared). The changed pixels of all the
    /// rectangle's short row spans are collected first (with where they
    /// live in the tiles and their old terms), scored in one
    /// [`FrameTerms::log_terms_at`] call so that the vectorised chunks are
    /// full, summed, and written back by tile.
    fn rescore_changed(
        &self,
        cache: &mut ParticleCache,
        rect: PixelRect,
        depth: &[f32],
        obs: &FrameTerms,
        chain: &OccChain,
        changed: &mut Changed,
    ) -> f64 {
        let occ = &mut cache.occ;
        let pix = &mut cache.pix;
        let tiles_x = pix.tiles_x;
        let (x0, x1) = (rect.x0 as usize, rect.x1 as usize);
        // Collect, branch-free: every pixel is written at slot `n`, which
        // advances only for a changed pixel (buffers sized for the whole
        // rectangle, plus one slot for the final overwrite).
        let cap = rect.width() as usize * rect.height() as usize + 1;
        changed.reset(cap);
        let Changed {
            idx,
            off: offs,
            depth: new_d,
            occ: prior,
            old,
            runs,
            tiles,
            ..
        } = &mut *changed;
        let (idx, offs, new_d) = (&mut idx[..cap], &mut offs[..cap], &mut new_d[..cap]);
        let (prior, old) = (&mut prior[..cap], &mut old[..cap]);
        let mut n = 0;
        for row in rect.y0 as usize..=rect.y1 as usize {
            let base = row * self.width;
            row_segments(tiles_x, row, x0, x1, |k, off, a, b| {
                let lo = base + a;
                let fresh = &depth[lo..=base + b];
                let m = fresh.len();
                let cached = pix.tile(k);
                let old_d = &cached.depth[off..off + m];
                let old_t = &cached.term[off..off + m];
                let (ot, pa, pb) = occ.prior_tile(k, chain);
                let ot = &ot[off..off + m];
                let start = n;
                let mut collect = |j: usize| {
                    let d = fresh[j];
                    // SAFETY: `n` counts changed pixels among those visited
                    // before this one, fewer than the rectangle's `cap − 1`
                    // pixels, and every buffer is `cap` long.
                    unsafe {
                        *idx.get_unchecked_mut(n) = (lo + j) as u32;
                        *offs.get_unchecked_mut(n) = (off + j) as u16;
                        *new_d.get_unchecked_mut(n) = d;
                        *prior.get_unchecked_mut(n) = predict(pa, pb, ot[j]);
                        *old.get_unchecked_mut(n) = old_t[j];
                    }
                    n += (d != old_d[j]) as usize;
                };
                // Groups of 8 pixels with no change (most of the rectangle
                // outside the moved box) are skipped with one comparison.
                let groups = m / SKIP;
                for g in 0..groups {
                    let r = g * SKIP..(g + 1) * SKIP;
                    let same = fresh[r.clone()]
                        .iter()
                        .zip(&old_d[r.clone()])
                        .fold(true, |acc, (a, b)| acc & (a == b));
                    if !same {
                        r.for_each(&mut collect);
                    }
                }
                (groups * SKIP..m).for_each(collect);
                if n > start {
                    let k = k as u32;
                    runs.push((k, start as u32, n as u32));
                    if !tiles.contains(&k) {
                        tiles.push(k);
                    }
                }
            });
        }
        if n == 0 {
            return 0.0;
        }
        let terms = &mut changed.term[..n];
        obs.log_terms_at(
            &changed.idx[..n],
            &changed.depth[..n],
            &changed.occ[..n],
            terms,
        );
        // Σ (new − old) in SUM_LANES f64 accumulators (a difference of two
        // f32 is exact in f64), in the fixed order of the list.
        let mut lanes = [0.0f64; SUM_LANES];
        let old = &changed.old[..n];
        let mut new_c = terms.chunks_exact(SUM_LANES);
        let mut old_c = old.chunks_exact(SUM_LANES);
        for (t, o) in (&mut new_c).zip(&mut old_c) {
            for l in 0..SUM_LANES {
                lanes[l] += t[l] as f64 - o[l] as f64;
            }
        }
        for (l, (t, o)) in new_c.remainder().iter().zip(old_c.remainder()).enumerate() {
            lanes[l] += *t as f64 - *o as f64;
        }
        // Store, tile by tile: each tile is made writable once (a
        // reference-count check, and a copy if shared), then every run in
        // it (a run is the changed pixels of one row segment) is written.
        let (offs, depths) = (&changed.off[..n], &changed.depth[..n]);
        for &k in &changed.tiles {
            let t = pix.tile_mut(k as usize);
            for &(_, start, end) in changed.runs.iter().filter(|r| r.0 == k) {
                let span = start as usize..end as usize;
                for ((&o, &v), &d) in offs[span.clone()]
                    .iter()
                    .zip(&terms[span.clone()])
                    .zip(&depths[span])
                {
                    t.term[o as usize] = v;
                    t.depth[o as usize] = d;
                }
            }
        }
        lanes.iter().sum()
    }

    /// Replaces the occlusion probabilities of the particle's final `state`
    /// by their posterior where it renders a surface (after the frame's
    /// last block). `rendered` is its whole image when a batch renderer
    /// drew it; otherwise the incremental cache's depths are used (normally
    /// already those of `state`) or, in full scoring, the footprints are
    /// drawn here.
    fn posterior(
        &self,
        cache: &mut ParticleCache,
        state: &K::State,
        obs: &FrameTerms,
        rendered: Option<&[f32]>,
    ) -> f64 {
        let chain = &self.chain;
        let incremental = self.is_incremental();
        // Poses of the final state (normally already cached, and then so
        // is its depth, in incremental scoring).
        let cached = incremental
            && cache.scored
            && cache.isos.len() == state.box_count()
            && cache
                .isos
                .iter()
                .enumerate()
                .all(|(i, a)| a == state.box_pose(i));
        if !cached {
            if incremental {
                // Keeps the cached render in step with the poses.
                self.score_first(cache, state, obs, chain);
            } else {
                self.set_poses(cache, state);
            }
        }
        // Only the objects' footprints hold rendered pixels; the posterior
        // elsewhere is the prior, which the lazy prediction gives without
        // visiting them.
        SPANS.with(|sp| {
            SCRATCH.with(|s| {
                let (rects, spans) = &mut *sp.borrow_mut();
                rects.clear();
                rects.extend(cache.rects.iter().flatten());
                union_spans(rects, spans);
                // The whole image, or `None`: the cache's depths.
                let mut scratch = s.borrow_mut();
                let image: Option<&[f32]> = match rendered {
                    Some(d) => Some(d),
                    None if incremental => None,
                    None => {
                        self.render_spans(cache, spans, &mut scratch);
                        Some(&scratch)
                    }
                };
                let tiles_x = cache.occ.tiles_x();
                let (pix, occ) = (&cache.pix, &mut cache.occ);
                for sp in spans.iter() {
                    let base = sp.y * self.width;
                    row_segments(tiles_x, sp.y, sp.x0, sp.x1, |k, off, a, b| {
                        let d = match image {
                            Some(depth) => &depth[base + a..=base + b],
                            None => &pix.tile(k).depth[off..=off + (b - a)],
                        };
                        let ot = occ.posterior_tile(k, chain);
                        obs.posterior_row(base + a, d, &mut ot[off..=off + (b - a)]);
                    });
                }
            })
        });
        // Terms and totals are recomputed at the next frame's first block.
        cache.scored = false;
        0.0
    }

    /// Checks that a batch of `states`, `caches` and outputs fits this
    /// model and `obs`, and that a frame was begun.
    fn check_batch(
        &self,
        obs: &FrameTerms,
        states: &[K::State],
        caches: &[ParticleCache],
        out: &[f64],
    ) -> Result<(), BoxError> {
        if obs.width() != self.width || obs.height() != self.height {
            return Err(format!(
                "observation is {}×{} but the model's camera is {}×{}",
                obs.width(),
                obs.height(),
                self.width,
                self.height
            )
            .into());
        }
        let n = states.len();
        if caches.len() != n || out.len() != n {
            return Err(format!(
                "{n} particles but {} caches and {} outputs",
                caches.len(),
                out.len()
            )
            .into());
        }
        let n_obj = self.shapes.len();
        if let Some(i) = states.iter().position(|s| s.box_count() != n_obj) {
            return Err(format!(
                "particle {i} has {} boxes, the model tracks {n_obj}",
                states[i].box_count()
            )
            .into());
        }
        if self.chain.epoch() == 0 {
            return Err("no frame was begun: call DepthModel::begin_frame before each step".into());
        }
        Ok(())
    }
}

impl<K: Kinematics> Model for DepthModel<K> {
    type State = K::State;
    type Aux = ParticleCache;
    type Observation = FrameTerms;

    fn noise_dim(&self) -> usize {
        self.kin.noise_dim()
    }

    /// The kinematics' ranking ([`Kinematics::group_priorities`]; for free
    /// boxes: nearest box first).
    fn group_priorities(&self, states: &[K::State], weights: &[f64]) -> Option<Vec<f64>> {
        self.kin.group_priorities(states, weights)
    }

    fn propagate(&self, previous: &K::State, noise: &[f64]) -> K::State {
        let mut out = previous.clone();
        self.kin.propagate_into(previous, noise, &mut out);
        out
    }

    fn propagate_into(&self, previous: &K::State, noise: &[f64], out: &mut K::State) {
        self.kin.propagate_into(previous, noise, out);
    }

    /// Only what the block's coordinates move is recomputed
    /// ([`Kinematics::propagate_block`]).
    fn propagate_block(
        &self,
        previous: &K::State,
        noise: &[f64],
        coords: &[usize],
        out: &mut K::State,
    ) {
        self.kin.propagate_block(previous, noise, coords, out);
    }

    fn log_likelihoods(
        &self,
        obs: &FrameTerms,
        batch: Batch<'_, K::State, ParticleCache>,
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        self.check_batch(obs, batch.states, batch.aux, out)?;
        self.path
            .score_batch(self, obs, batch.states, batch.aux, out, batch.block == 0)
    }

    fn end_frame(
        &self,
        obs: &FrameTerms,
        states: &[K::State],
        aux: &mut [ParticleCache],
    ) -> Result<(), BoxError> {
        let mut scratch = vec![0.0; states.len()];
        self.check_batch(obs, states, aux, &scratch)?;
        self.path.end_frame(self, obs, states, aux, &mut scratch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::process::NOISE_PER_BODY;
    use crate::test_scene::{batch_call, jitter, observation, scene, try_batch_call};
    use cpf::{Blocks, CoordinateParticleFilter, Criterion, FilterConfig, Scheme};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn build(shapes: &[Shape], cam: &Camera, scoring: Scoring) -> DepthModel {
        DepthModel::new(shapes, cam, ModelConfig::default(), scoring).unwrap()
    }

    /// An incremental and a full model of the same scene.
    fn both_modes(shapes: &[Shape], cam: &Camera) -> (DepthModel, DepthModel) {
        (
            build(shapes, cam, Scoring::Incremental),
            build(shapes, cam, Scoring::Full),
        )
    }

    /// Begins a frame of 1/30 s in each model.
    fn begin(models: [&mut DepthModel; 2]) {
        for m in models {
            m.begin_frame(1.0 / 30.0);
        }
    }

    /// `n` particles at rest near `gt` (1 cm / 0.01 rad jitter).
    fn jittered_states(gt: &[Isometry3<f64>], rng: &mut ChaCha8Rng, n: usize) -> Vec<RigidState> {
        (0..n)
            .map(|_| RigidState::at_rest(&jitter(gt, rng, 0.01)))
            .collect()
    }

    /// Asserts that the incremental scores `li` equal the full ones `lf`
    /// (finite) to rounding; returns how many were compared.
    fn assert_scores_agree(li: &[f64], lf: &[f64], what: &str) -> usize {
        assert_eq!(li.len(), lf.len(), "{what}");
        for (a, b) in li.iter().zip(lf) {
            assert!(b.is_finite(), "{what}: {b}");
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1.0),
                "{what}: {a} vs {b}"
            );
        }
        li.len()
    }

    /// Ends the frame in both models (incremental, full) for `states` and
    /// asserts that every particle's occlusion posterior is the same.
    fn end_frames_agree(
        ends: [(&DepthModel, &FrameTerms, &mut Vec<ParticleCache>); 2],
        states: &[RigidState],
        what: &str,
    ) {
        let [(inc, obs_i, aux_i), (full, obs_f, aux_f)] = ends;
        inc.end_frame(obs_i, states, aux_i).unwrap();
        full.end_frame(obs_f, states, aux_f).unwrap();
        for (a, b) in aux_i.iter().zip(aux_f.iter()) {
            assert_eq!(inc.occlusion(a), full.occlusion(b), "{what}");
        }
    }

    #[test]
    fn incremental_and_full_log_likelihoods_agree() {
        let (shapes, gt, cam) = scene();
        let n = 12;
        let (mut inc, mut full) = both_modes(&shapes, &cam);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut states = jittered_states(&gt, &mut rng, n);
        let mut aux_i = inc.initial_aux(n);
        let mut aux_f = full.initial_aux(n);
        let mut checked = 0;
        for frame in 0..3u64 {
            begin([&mut inc, &mut full]);
            let obs_depth = observation(&shapes, &gt, &cam, frame);
            let obs_i = inc.observe(&obs_depth).unwrap();
            let obs_f = full.observe(&obs_depth).unwrap();
            for block in 0..8 {
                if block > 0 {
                    // Move one object per particle (as a CPF block does),
                    // sometimes off-screen or onto another object.
                    let j = block % shapes.len();
                    for s in states.iter_mut() {
                        let p = s.bodies[j].pose;
                        let step = if block == 5 { 0.8 } else { 0.01 };
                        s.bodies[j].pose = jitter(&[p], &mut rng, step)[0];
                    }
                }
                let li = batch_call(&inc, &obs_i, frame, block, &states, &mut aux_i);
                let lf = batch_call(&full, &obs_f, frame, block, &states, &mut aux_f);
                checked += assert_scores_agree(&li, &lf, &format!("frame {frame} block {block}"));
                if block == 3 {
                    // Resampling duplicates particles: particle i takes
                    // particle i/2's state and cache.
                    let parents: Vec<usize> = (0..n).map(|i| i / 2).collect();
                    states = parents.iter().map(|&p| states[p].clone()).collect();
                    aux_i = parents.iter().map(|&p| aux_i[p].clone()).collect();
                    aux_f = parents.iter().map(|&p| aux_f[p].clone()).collect();
                }
            }
            let ends = [(&inc, &obs_i, &mut aux_i), (&full, &obs_f, &mut aux_f)];
            end_frames_agree(ends, &states, &format!("frame {frame}"));
        }
        assert_eq!(checked, 3 * 8 * n);
        // The occlusion posterior moved off its prior where the occluder is.
        assert!(inc.occlusion(&aux_i[0]).iter().any(|&o| o > 0.5));
    }

    /// `end_frame` with states other than the last scored ones (the path
    /// that re-renders before the posterior): the occlusion equals the
    /// full mode's, and the next frame's scores still agree.
    #[test]
    fn end_frame_with_unscored_states_matches_full_mode() {
        let (shapes, gt, cam) = scene();
        let n = 6;
        let (mut inc, mut full) = both_modes(&shapes, &cam);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut states = jittered_states(&gt, &mut rng, n);
        let (mut aux_i, mut aux_f) = (inc.initial_aux(n), full.initial_aux(n));
        for frame in 0..2u64 {
            begin([&mut inc, &mut full]);
            let depth = observation(&shapes, &gt, &cam, frame);
            let (obs_i, obs_f) = (inc.observe(&depth).unwrap(), full.observe(&depth).unwrap());
            let li = batch_call(&inc, &obs_i, frame, 0, &states, &mut aux_i);
            let lf = batch_call(&full, &obs_f, frame, 0, &states, &mut aux_f);
            assert_scores_agree(&li, &lf, &format!("frame {frame}"));
            // Move every object before the posterior, without scoring.
            for s in states.iter_mut() {
                for b in s.bodies.iter_mut() {
                    b.pose = jitter(&[b.pose], &mut rng, 0.02)[0];
                }
            }
            let ends = [(&inc, &obs_i, &mut aux_i), (&full, &obs_f, &mut aux_f)];
            end_frames_agree(ends, &states, &format!("frame {frame}"));
        }
    }

    #[test]
    fn likelihood_prefers_the_true_pose() {
        let (shapes, gt, cam) = scene();
        let mut model = build(&shapes, &cam, Scoring::Incremental);
        model.begin_frame(1.0 / 30.0);
        let obs = model.observe(&observation(&shapes, &gt, &cam, 0)).unwrap();
        let mut off = gt.clone();
        off[1] = crate::pose::apply_delta(
            &gt[1],
            &nalgebra::Vector6::new(0.02, 0.0, 0.0, 0.0, 0.0, 0.0),
        );
        let states = vec![RigidState::at_rest(&gt), RigidState::at_rest(&off)];
        let mut aux = model.initial_aux(2);
        let l = batch_call(&model, &obs, 0, 0, &states, &mut aux);
        assert!(l[0] > l[1] + 5.0, "{l:?}");
    }

    #[test]
    fn cpf_without_resampling_weighs_like_the_pf() {
        // With no resampling between blocks, the CPF's weights after a frame
        // are those the bootstrap PF gives the same final particles:
        // w ∝ exp(L(final state)), whatever the path through the blocks.
        let (shapes, gt, cam) = scene();
        let d = NOISE_PER_BODY * shapes.len();
        let n = 16;
        let mut model = build(&shapes, &cam, Scoring::Incremental);
        let cfg = FilterConfig::new(Blocks::per_coordinate(d).unwrap())
            .with_seed(5)
            .with_resampling(Scheme::default(), Criterion::Never);
        let mut filter = CoordinateParticleFilter::new(
            cfg,
            vec![RigidState::at_rest(&gt); n],
            model.initial_aux(n),
        )
        .unwrap();
        let depth = observation(&shapes, &gt, &cam, 1);
        model.begin_frame(1.0 / 30.0);
        let obs = model.observe(&depth).unwrap();
        filter.step(&model, &obs).unwrap();
        // The PF's view: score the final particles afresh, in one batch.
        let mut pf_model = build(&shapes, &cam, Scoring::Full);
        pf_model.begin_frame(1.0 / 30.0);
        let obs_pf = pf_model.observe(&depth).unwrap();
        let mut aux = pf_model.initial_aux(n);
        let l = batch_call(&pf_model, &obs_pf, 0, 0, filter.states(), &mut aux);
        let m = l.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let z: f64 = l.iter().map(|v| (v - m).exp()).sum();
        for (w, v) in filter.weights().iter().zip(&l) {
            let pf_w = (v - m).exp() / z;
            assert!((w - pf_w).abs() < 1e-9, "{w} vs {pf_w}");
        }
        // And the particles did spread (the test is not vacuous).
        assert!(filter.weights().iter().any(|&w| w < 0.5 / n as f64));
    }

    #[test]
    fn block_propagation_equals_full_propagation() {
        let (shapes, gt, cam) = scene();
        let model = build(&shapes, &cam, Scoring::Incremental);
        let prev = RigidState::at_rest(&gt);
        let mut noise = vec![0.0; model.noise_dim()];
        noise[0] = 1.0;
        let mut out = prev.clone();
        model.propagate_into(&prev, &noise, &mut out);
        assert_eq!(out, model.propagate(&prev, &noise));
        assert!((out.bodies[0].pose.translation.x - gt[0].translation.x - 0.0025).abs() < 1e-12);
        // A later block samples coordinate 7 (body 1): only body 1 moves,
        // and the result is what a full propagation gives.
        noise[7] = -0.5;
        let before = out.clone();
        model.propagate_block(&prev, &noise, &[7], &mut out);
        assert_eq!(out, model.propagate(&prev, &noise));
        assert_ne!(out.bodies[1], before.bodies[1]);
        assert_eq!(out.bodies[0], before.bodies[0]);
        assert_eq!(out.bodies[2], before.bodies[2]);
        // A per-object block (body 2's six coordinates).
        noise[12..18].fill(0.3);
        model.propagate_block(&prev, &noise, &[12, 13, 14, 15, 16, 17], &mut out);
        assert_eq!(out, model.propagate(&prev, &noise));
    }

    #[test]
    fn scoring_before_a_frame_was_begun_is_an_error() {
        let (shapes, gt, cam) = scene();
        let m = build(&shapes, &cam, Scoring::Incremental);
        let obs = m.observe(&observation(&shapes, &gt, &cam, 0)).unwrap();
        let states = vec![RigidState::at_rest(&gt); 2];
        let mut aux = m.initial_aux(2);
        let e = m.end_frame(&obs, &states, &mut aux).unwrap_err();
        assert!(e.to_string().contains("begin_frame"), "{e}");
        let e = try_batch_call(&m, &obs, 0, 0, &states, &mut aux).unwrap_err();
        assert!(e.to_string().contains("begin_frame"), "{e}");
    }
}
