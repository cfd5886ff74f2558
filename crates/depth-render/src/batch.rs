//! The batch-rendering API every backend implements: [`BatchRenderer`],
//! what a backend reports ([`BackendInfo`], [`Backend`]), the choice of one
//! ([`BackendChoice`]) and the checks every backend makes of a batch.

use std::fmt;
use std::str::FromStr;

use crate::camera::Camera;
use crate::error::RenderError;
use crate::pose::RenderPose;
use crate::scene::Shape;

/// Which backend rendered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// The rayon CPU rasteriser.
    Cpu,
    /// wgpu (Vulkan, GL, Metal or DX12, on a hardware or software adapter).
    Wgpu,
}

/// Which backend to use, as the user asks for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BackendChoice {
    /// wgpu on a hardware adapter; the CPU backend when the only adapter is
    /// a software one (llvmpipe, lavapipe) or there is none.
    #[default]
    Auto,
    /// Always the CPU backend.
    Cpu,
    /// Always wgpu (any adapter, software included); an error if none.
    Wgpu,
}

impl FromStr for BackendChoice {
    type Err = RenderError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(BackendChoice::Auto),
            "cpu" => Ok(BackendChoice::Cpu),
            "wgpu" | "gpu" => Ok(BackendChoice::Wgpu),
            _ => Err(RenderError::invalid(
                "backend",
                format!("unknown backend {s:?} (expected auto, cpu or wgpu)"),
            )),
        }
    }
}

impl fmt::Display for BackendChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BackendChoice::Auto => "auto",
            BackendChoice::Cpu => "cpu",
            BackendChoice::Wgpu => "wgpu",
        })
    }
}

/// What a renderer runs on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BackendInfo {
    /// The backend.
    pub backend: Backend,
    /// The adapter: `"cpu (rayon, N threads)"` or wgpu's adapter name.
    pub adapter: String,
    /// wgpu's graphics API (`"Vulkan"`, `"Gl"`, …); empty for the CPU.
    pub api: String,
    /// wgpu's device type (`"DiscreteGpu"`, `"Cpu"`, …); `"Cpu"` for the CPU backend.
    pub device_type: String,
    /// Why `auto` chose what it chose, if it had to choose.
    pub note: Option<String>,
}

impl BackendInfo {
    /// The CPU backend's description.
    pub fn cpu() -> BackendInfo {
        BackendInfo {
            backend: Backend::Cpu,
            adapter: format!("cpu (rayon, {} threads)", rayon::current_num_threads()),
            api: String::new(),
            device_type: "Cpu".to_string(),
            note: None,
        }
    }
}

impl fmt::Display for BackendInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.backend {
            Backend::Cpu => write!(f, "backend cpu, adapter {}", self.adapter)?,
            Backend::Wgpu => write!(
                f,
                "backend wgpu ({}), adapter {} [{}]",
                self.api, self.adapter, self.device_type
            )?,
        }
        if let Some(n) = &self.note {
            write!(f, " ({n})")?;
        }
        Ok(())
    }
}

/// A backend that renders batches of hypotheses.
///
/// A batch is `n` hypotheses sharing a camera and a shape list, differing in
/// poses: `poses` is hypothesis-major, `shapes.len()` poses per hypothesis
/// (pose `h · shapes.len() + i` places `shapes[i]` in hypothesis `h`).
pub trait BatchRenderer {
    /// What this renderer runs on.
    fn info(&self) -> BackendInfo;

    /// Largest image side (width or height of one hypothesis) accepted.
    fn max_dimension(&self) -> u32;

    /// Renders `n = out.len() / (width · height)` hypotheses into `out`
    /// (hypothesis-major; each tile row-major), [`crate::NO_SURFACE`] where
    /// nothing renders. Errors if `out.len()` is not a multiple of the tile
    /// size or `poses.len() != n · shapes.len()`.
    fn render_batch<P: RenderPose>(
        &mut self,
        camera: &Camera,
        shapes: &[Shape],
        poses: &[P],
        out: &mut [f32],
    ) -> Result<(), RenderError>;
}

/// Validates a batch: shapes, pose count and output size. Returns `n`.
pub(crate) fn check_batch(
    camera: &Camera,
    shapes: &[Shape],
    n_poses: usize,
    out_len: usize,
) -> Result<usize, RenderError> {
    camera.validate()?;
    for (i, s) in shapes.iter().enumerate() {
        s.validate(&format!("shapes[{i}]"))?;
    }
    let tile = camera.pixel_count();
    if !out_len.is_multiple_of(tile) {
        return Err(RenderError::invalid(
            "out",
            format!(
                "length {out_len} is not a multiple of the {}×{} tile",
                camera.width, camera.height
            ),
        ));
    }
    let n = out_len / tile;
    if n_poses != n * shapes.len() {
        return Err(RenderError::invalid(
            "poses",
            format!(
                "{n_poses} poses, expected {n} hypotheses × {} objects = {}",
                shapes.len(),
                n * shapes.len()
            ),
        ));
    }
    Ok(n)
}
