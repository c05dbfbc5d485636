//! glTF 2.0 meshes: `.glb` (binary) and `.gltf` (JSON with the buffer embedded
//! as a base64 data URI).
//!
//! # Reading
//!
//! [`decode`] takes every `TRIANGLES` primitive of every mesh of the file
//! (node transforms and the scene graph are ignored), merges them and welds
//! vertices: two vertices are one node when their POSITION is the same `f32`
//! triple, bit for bit (`-0.0` counts as `0.0`), *and* their (u, v) is the
//! same, so that a texture seam, where one position carries two (u, v), stays
//! open. Where (u, v) comes from is the caller's choice ([`UvSource`]):
//! `TEXCOORD_0`, the x and y of POSITION (graphs z = f(u, v)), or the
//! inversion of x(u, v) for each position.
//!
//! A file written by [`encode_glb`] or [`encode_gltf`] carries the original
//! cells in the glTF mesh's `extras` as `{"beltrami": {"cells": [...]}}`.
//! When the file still has the encoder's layout (one primitive, one vertex per
//! node, the triangles exactly the encoder's split of those cells), the cells
//! are read from there, so quadrilaterals come back as quadrilaterals and
//! nodes keep their numbering. Otherwise (say the file went through an editor
//! that kept the extras but reordered the vertices) the triangles are used.
//!
//! Triangles keep the file's winding. glTF winds front faces counter-clockwise
//! seen from outside, which may be clockwise in (u, v); [`Mesh::validate`]
//! reorients a mesh that is clockwise as a whole.
//!
//! Input is untrusted. Buffers come only from the `.glb` BIN chunk or from
//! `data:` URIs (never from files or the network); every accessor is checked
//! against its buffer view and buffer before it is read; counts are checked
//! against [`GltfLimits`] before anything is allocated for them; non-finite
//! positions and (u, v), index values out of range and degenerate triangles
//! are errors that name the mesh, primitive and vertex or triangle.
//!
//! # Writing
//!
//! One vertex per mesh node, in node order: POSITION = x(u, v), NORMAL = the
//! unit normal x_u × x_v / |x_u × x_v|, TEXCOORD_0 = (u, v), all `f32`, and
//! optionally COLOR_0, a blue (0°) to red (45° and more) colour per node from
//! the mean deviation from orthogonality of the cells around it. Cells are
//! counter-clockwise in (u, v), which is counter-clockwise seen from the side
//! x_u × x_v points to, so the triangles keep the (u, v) order; a quad
//! `[a, b, c, d]` is split into `(a, b, c)` and `(a, c, d)`.

mod read;
mod weld;
mod write;

pub use read::{GltfLimits, UvSource};
pub use write::{encode_glb, encode_glb_to, encode_gltf};

use super::FormatError;
use crate::solver::mesh::Mesh;
use crate::solver::surface::Surface;
use read::{
    UvReader, check_limits, err, parse, read_primitive, resolve_buffers, triangle_primitives,
};
use weld::{extras_cells, is_split_of, weld};

/// Reads a mesh from a `.glb` or `.gltf` file (see the module documentation).
///
/// Checks the file, the accessors, index range, finiteness and degenerate
/// triangles; the geometric checks (inside the domain, orientation) are
/// [`Mesh::validate`]'s.
pub fn decode(
    bytes: &[u8],
    uv_source: UvSource,
    surface: &dyn Surface,
    limits: &GltfLimits,
) -> Result<Mesh, FormatError> {
    if let UvSource::Project { tolerance } = uv_source
        && !(tolerance.is_finite() && tolerance >= 0.0)
    {
        return Err(err(format!(
            "the projection tolerance must be a finite number ≥ 0, got {tolerance}"
        )));
    }
    let (root, blob) = parse(bytes)?;
    let buffers = resolve_buffers(&root, blob.as_deref())?;
    let primitives = triangle_primitives(&root)?;
    check_limits(&root, &primitives, limits)?;

    let mut uvs = UvReader::new(uv_source, surface);
    let mut raw = Vec::with_capacity(primitives.len());
    for p in &primitives {
        raw.push(read_primitive(&root, &buffers, p, &mut uvs)?);
    }

    // The encoder's own layout: keep its nodes and cells.
    if let [only] = raw.as_slice()
        && let Some(cells) = root.meshes[only.at.mesh]
            .extras
            .as_deref()
            .and_then(extras_cells)
        && only
            .indices
            .as_deref()
            .is_some_and(|indices| is_split_of(&cells, indices))
    {
        let only = raw.pop().expect("one primitive");
        return Ok(Mesh::from_indices(only.uv, &cells)?);
    }
    weld(&raw)
}

#[cfg(test)]
mod tests;
