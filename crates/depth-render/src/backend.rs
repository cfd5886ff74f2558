//! The [`Renderer`] that picks a backend ([`BackendChoice`]) and renders
//! through it; the API it implements ([`BatchRenderer`]) and what it reports
//! ([`BackendInfo`]) are [`crate::batch`]'s, named here too.

use crate::camera::Camera;
use crate::cpu::CpuRenderer;
use crate::error::RenderError;
#[cfg(feature = "wgpu")]
use crate::gpu::WgpuRenderer;
use crate::pose::RenderPose;
use crate::scene::Shape;

pub use crate::batch::{Backend, BackendChoice, BackendInfo, BatchRenderer};

/// Why `BackendChoice::Wgpu` fails in a build without the `wgpu` feature.
#[cfg(not(feature = "wgpu"))]
const NO_WGPU: &str =
    "this build of depth-render has no wgpu backend (cargo feature `wgpu` is off)";

/// A renderer on whichever backend was chosen: the type applications hold.
#[derive(Debug)]
pub enum Renderer {
    /// The CPU backend.
    Cpu(CpuRenderer),
    /// The wgpu backend (cargo feature `wgpu`).
    #[cfg(feature = "wgpu")]
    Wgpu(Box<WgpuRenderer>),
}

impl Renderer {
    /// A renderer on the chosen backend. `Auto` never fails: it falls back to
    /// the CPU and says why in [`BackendInfo::note`]. `Wgpu` fails with an
    /// error saying what to install when no adapter exists.
    pub fn new(choice: BackendChoice) -> Result<Renderer, RenderError> {
        match choice {
            BackendChoice::Cpu => Ok(Renderer::Cpu(CpuRenderer::new())),
            #[cfg(feature = "wgpu")]
            BackendChoice::Wgpu => Ok(Renderer::Wgpu(Box::new(WgpuRenderer::new()?))),
            #[cfg(not(feature = "wgpu"))]
            BackendChoice::Wgpu => Err(RenderError::Gpu(NO_WGPU.into())),
            BackendChoice::Auto => Ok(Self::auto()),
        }
    }

    /// The CPU backend.
    pub fn cpu() -> Renderer {
        Renderer::Cpu(CpuRenderer::new())
    }

    #[cfg(not(feature = "wgpu"))]
    fn auto() -> Renderer {
        Renderer::Cpu(CpuRenderer::new()).with_note(format!("auto: {NO_WGPU}"))
    }

    #[cfg(feature = "wgpu")]
    fn auto() -> Renderer {
        match WgpuRenderer::new_hardware_only() {
            Ok(Ok(g)) => Renderer::Wgpu(Box::new(g)),
            Ok(Err(soft)) => Renderer::Cpu(CpuRenderer::new()).with_note(format!(
                "auto: the only wgpu adapter is the software {soft}, the cpu backend is faster"
            )),
            Err(e) => Renderer::Cpu(CpuRenderer::new())
                .with_note(format!("auto: no usable wgpu adapter ({e})")),
        }
    }

    // Without the `wgpu` feature the CPU is the only variant.
    #[allow(irrefutable_let_patterns)]
    fn with_note(mut self, note: String) -> Renderer {
        if let Renderer::Cpu(c) = &mut self {
            c.note = Some(note);
        }
        self
    }
}

impl BatchRenderer for Renderer {
    fn info(&self) -> BackendInfo {
        match self {
            Renderer::Cpu(c) => c.info(),
            #[cfg(feature = "wgpu")]
            Renderer::Wgpu(g) => g.info(),
        }
    }

    fn max_dimension(&self) -> u32 {
        match self {
            Renderer::Cpu(c) => c.max_dimension(),
            #[cfg(feature = "wgpu")]
            Renderer::Wgpu(g) => g.max_dimension(),
        }
    }

    fn render_batch<P: RenderPose>(
        &mut self,
        camera: &Camera,
        shapes: &[Shape],
        poses: &[P],
        out: &mut [f32],
    ) -> Result<(), RenderError> {
        match self {
            Renderer::Cpu(c) => c.render_batch(camera, shapes, poses, out),
            #[cfg(feature = "wgpu")]
            Renderer::Wgpu(g) => g.render_batch(camera, shapes, poses, out),
        }
    }
}
