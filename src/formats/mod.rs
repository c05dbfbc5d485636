//! Mesh file formats: decoding to and encoding from the solver's [`Mesh`],
//! and nothing else (no numerics beyond evaluating the surface for output and,
//! for glTF read without texture coordinates, inverting it).
//!
//! [`Mesh`]: crate::solver::mesh::Mesh

pub mod gltf;
pub mod json;

use crate::solver::mesh::MeshError;

/// Why a mesh could not be written in a format.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// A `.glb` states its length, header and chunks included, as a `u32`.
    #[error("the mesh is too large for a .glb ({length} bytes)")]
    TooLargeForGlb { length: usize },
}

impl From<EncodeError> for std::io::Error {
    fn from(e: EncodeError) -> Self {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, e.to_string())
    }
}

/// Why a mesh file could not be read. Every variant names what is wrong and,
/// where the parser knows it, where.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FormatError {
    /// Not JSON, or JSON of the wrong shape; the message names the field or
    /// entry and the line and column.
    #[error("mesh JSON: {0}")]
    Json(String),
    /// `xyz` is present but does not hold one position per node.
    #[error("mesh JSON: xyz has {xyz} entries but uv has {nodes} nodes (one [x, y, z] per node)")]
    XyzLength { xyz: usize, nodes: usize },
    /// Not glTF, glTF this reader does not accept (external buffers, other
    /// primitive modes), or glTF whose data is out of bounds, non-finite or too
    /// large; the message names the mesh, primitive, accessor or vertex.
    #[error("glTF: {0}")]
    Gltf(String),
    /// Well-formed, but not a mesh (bad cell arity, node index out of range).
    #[error("invalid mesh: {0}")]
    Mesh(#[from] MeshError),
}
