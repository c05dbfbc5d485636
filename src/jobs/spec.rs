//! What a job asks for, as the store keeps it.

use serde::{Deserialize, Serialize};

use crate::solver::Params;
use crate::solver::surface::SurfaceSpec;

/// The input mesh's size and where it came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeshInfo {
    pub nodes: usize,
    pub cells: usize,
    /// `json`, `glb`, `gltf`, or the generator spec (`structured:101x51`, …).
    pub source: String,
}

/// A job's description: the surface, the solver parameters (every field
/// filled in), and the input mesh's summary. The mesh itself is the job's input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobSpec {
    pub surface: SurfaceSpec,
    pub params: Params,
    pub mesh: MeshInfo,
}
