//! From the primitives as read to a mesh: the cells the encoder wrote in the
//! extras, when the file still has the encoder's layout, or else the
//! triangles with their vertices welded, one node per distinct position and
//! (u, v).

use std::collections::HashMap;

use gltf_json::extras::RawValue;
use serde::Deserialize;

use super::read::{RawPrimitive, err, position_key};
use crate::formats::FormatError;
use crate::solver::mesh::{Cell, Mesh, RawCell};

/// The extras the encoder writes on the glTF mesh.
#[derive(Deserialize)]
struct Extras {
    beltrami: Option<BeltramiExtras>,
}

#[derive(Deserialize)]
struct BeltramiExtras {
    cells: Vec<ExtrasCell>,
}

/// One cell of the extras: a list of integers, read without a vector.
struct ExtrasCell(RawCell);

impl<'de> Deserialize<'de> for ExtrasCell {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = ExtrasCell;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a list of node indices")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<ExtrasCell, A::Error> {
                let mut cell = RawCell::default();
                while let Some(i) = seq.next_element::<i64>()? {
                    cell.push(i);
                }
                Ok(ExtrasCell(cell))
            }
        }
        d.deserialize_seq(V)
    }
}

/// The cells in a mesh's extras, if they are there in the encoder's shape.
pub(super) fn extras_cells(raw: &RawValue) -> Option<Vec<RawCell>> {
    let cells = serde_json::from_str::<Extras>(raw.get())
        .ok()?
        .beltrami?
        .cells;
    Some(cells.into_iter().map(|c| c.0).collect())
}

/// Whether `indices` are exactly the encoder's triangles of `cells`.
pub(super) fn is_split_of(cells: &[RawCell], indices: &[u32]) -> bool {
    let mut k = 0;
    for c in cells {
        let (corners, nodes): (&[usize], _) = match c.nodes() {
            Some(n @ [_, _, _]) => (&[0, 1, 2], n),
            Some(n @ [_, _, _, _]) => (&[0, 1, 2, 0, 2, 3], n),
            _ => return false,
        };
        for &j in corners {
            if indices.get(k).map(|&i| i as i64) != Some(nodes[j]) {
                return false;
            }
            k += 1;
        }
    }
    k == indices.len()
}

/// Merges the primitives, one node per distinct (position, (u, v)).
pub(super) fn weld(raw: &[RawPrimitive]) -> Result<Mesh, FormatError> {
    let mut nodes: HashMap<([u32; 3], [u64; 2]), usize> = HashMap::new();
    let mut uv = Vec::new();
    let mut cells = Vec::new();
    for p in raw {
        let node_of: Vec<usize> = p
            .positions
            .iter()
            .zip(&p.uv)
            .map(|(x, w)| {
                let key = (position_key(x), w.map(|c| (c + 0.0).to_bits()));
                *nodes.entry(key).or_insert_with(|| {
                    uv.push(*w);
                    uv.len() - 1
                })
            })
            .collect();
        let corner = |k: usize| p.indices.as_ref().map_or(k, |i| i[k] as usize);
        let corners = p.indices.as_ref().map_or(p.positions.len(), Vec::len);
        for t in 0..corners / 3 {
            let v = [corner(3 * t), corner(3 * t + 1), corner(3 * t + 2)];
            let n = v.map(|k| node_of[k]);
            for (a, b) in [(0, 1), (1, 2), (0, 2)] {
                if n[a] == n[b] {
                    return Err(err(format!(
                        "{} triangle {t} is degenerate: its vertices {} and {} are the same node \
                         (same position and (u, v))",
                        p.at, v[a], v[b]
                    )));
                }
            }
            cells.push(Cell::Tri(n));
        }
    }
    Ok(Mesh::new(uv, cells))
}
