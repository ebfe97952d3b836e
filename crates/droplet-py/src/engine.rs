//! The backend behind a Python `Simulation`: the CPU engine or the GPU one
//! (`Scene.build(backend=...)`), used through the `Backend` interface, plus the state
//! arrays in the order the Python side hands them out.

use droplet::backend::{Backend, CpuBackend};
use droplet_gpu::GpuBackend;

/// The backends `Scene.build` takes, as `backend=` spells them.
pub const BACKENDS: [&str; 2] = ["cpu", "gpu"];

/// A built backend.
#[derive(Debug)]
pub enum Engine {
    /// The CPU engine: its arrays are read in its slot order.
    Cpu(Box<CpuBackend>),
    /// The wgpu backend: its arrays come from its frame, in id order.
    Gpu(Box<GpuBackend>),
}

impl std::ops::Deref for Engine {
    type Target = dyn Backend;

    fn deref(&self) -> &Self::Target {
        match self {
            Self::Cpu(b) => b.as_ref(),
            Self::Gpu(b) => b.as_ref(),
        }
    }
}

impl std::ops::DerefMut for Engine {
    fn deref_mut(&mut self) -> &mut Self::Target {
        match self {
            Self::Cpu(b) => b.as_mut(),
            Self::Gpu(b) => b.as_mut(),
        }
    }
}

impl Engine {
    /// Positions (m) in the handed-out order.
    pub fn positions(&self) -> Vec<[f32; 3]> {
        match self {
            Self::Cpu(b) => rows(b.simulation().positions()),
            Self::Gpu(b) => b.frame().positions,
        }
    }

    /// Velocities (m/s) in the handed-out order.
    pub fn velocities(&self) -> Vec<[f32; 3]> {
        match self {
            Self::Cpu(b) => rows(b.simulation().velocities()),
            Self::Gpu(b) => b.frame().velocities,
        }
    }

    /// Densities (kg/m^3) in the handed-out order.
    pub fn densities(&self) -> Vec<f32> {
        match self {
            Self::Cpu(b) => b.simulation().densities().to_vec(),
            Self::Gpu(b) => b.frame().densities,
        }
    }

    /// Pressures (Pa) in the handed-out order.
    pub fn pressures(&self) -> Vec<f32> {
        match self {
            Self::Cpu(b) => b.simulation().pressures().to_vec(),
            Self::Gpu(b) => b.frame().pressures,
        }
    }

    /// The particle id of each row of the arrays above.
    pub fn ids(&self) -> Vec<u32> {
        match self {
            Self::Cpu(b) => b.simulation().ids().to_vec(),
            Self::Gpu(b) => (0..b.len() as u32).collect(),
        }
    }
}

fn rows(v: &[glam::Vec3A]) -> Vec<[f32; 3]> {
    v.iter().map(|v| v.to_array()).collect()
}
