//! The JSON mesh format (`api/schemas/mesh.schema.json`):
//!
//! ```json
//! {"uv": [[u, v], ...], "cells": [[i, j, k] or [i, j, k, l], ...], "xyz": [[x, y, z], ...]}
//! ```
//!
//! `uv` are the nodes in the parameter domain, `cells` counter-clockwise
//! triangles and quadrilaterals as 0-based node indices. `xyz` is optional on
//! input and ignored (positions always come from the surface x(u, v)); when
//! present it must have one entry per node. Other top-level fields are
//! ignored, so tools may add metadata. Output always carries `xyz`.
//!
//! Numbers are written in the shortest form that reads back to the same
//! `f64`, and read with serde_json's `float_roundtrip` parser (its default
//! parser may miss by one ulp), so a decode of an encode gives back the mesh
//! bit for bit.

use std::fmt;
use std::io::{self, BufWriter, Write};
use std::marker::PhantomData;

use serde::de::{self, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};

use super::FormatError;
use crate::solver::mesh::{Mesh, RawCell};
use crate::solver::surface::Surface;

/// Reads a mesh from JSON. Checks the JSON shape, cell arity and index range;
/// the geometric checks (finite, inside the domain, orientation) are
/// [`Mesh::validate`]'s, for the surface the mesh is used with.
pub fn decode(bytes: &[u8]) -> Result<Mesh, FormatError> {
    let Document(raw) = serde_json::from_slice(bytes).map_err(|e| json_error(bytes, &e))?;
    let uv = raw.uv.0;
    if let Some(Count(xyz)) = raw.xyz
        && xyz != uv.len()
    {
        return Err(FormatError::XyzLength {
            xyz,
            nodes: uv.len(),
        });
    }
    Ok(Mesh::from_indices(uv, &raw.cells.0)?)
}

/// A JSON error, saying so when the fault is a `NaN` or `Infinity` literal
/// (which some writers emit, but JSON does not allow).
fn json_error(bytes: &[u8], e: &serde_json::Error) -> FormatError {
    let at = (e.line() > 0)
        .then(|| {
            let line = bytes.split(|&b| b == b'\n').nth(e.line() - 1)?;
            line.get(e.column().saturating_sub(1)..)
        })
        .flatten()
        .unwrap_or_default();
    let at = at.strip_prefix(b"-").unwrap_or(at);
    if at.starts_with(b"NaN") || at.starts_with(b"Infinity") {
        return FormatError::Json(format!(
            "non-finite number (NaN or Infinity) at line {} column {}: coordinates must be finite",
            e.line(),
            e.column()
        ));
    }
    FormatError::Json(e.to_string())
}

/// The mesh as JSON, with `xyz` the surface's position of every node.
pub fn encode(mesh: &Mesh, surface: &dyn Surface) -> Vec<u8> {
    let mut out = Vec::with_capacity(80 * mesh.uv.len() + 20 * mesh.cells.len() + 64);
    encode_to(mesh, surface, &mut out).expect("writing to a Vec cannot fail");
    out
}

/// Writes the mesh as JSON to `w`, element by element (no document is built
/// in memory), with `xyz` the surface's position of every node. One array
/// element per line. A non-finite coordinate, which JSON cannot express, is
/// written as `null` (a validated mesh has none in `uv`; a surface may give one
/// in `xyz`).
pub fn encode_to<W: Write>(mesh: &Mesh, surface: &dyn Surface, w: W) -> io::Result<()> {
    let mut w = BufWriter::with_capacity(1 << 16, w);
    w.write_all(b"{\"uv\": ")?;
    write_array(&mut w, mesh.uv.iter())?;
    w.write_all(b",\n\"cells\": ")?;
    write_array(&mut w, mesh.cells.iter().map(|c| c.nodes()))?;
    w.write_all(b",\n\"xyz\": ")?;
    write_array(&mut w, mesh.uv.iter().map(|p| surface.position(p[0], p[1])))?;
    w.write_all(b"}\n")?;
    w.flush()
}

fn write_array<W: Write, T: Serialize>(
    w: &mut W,
    items: impl Iterator<Item = T>,
) -> io::Result<()> {
    w.write_all(b"[")?;
    for (k, item) in items.enumerate() {
        w.write_all(if k == 0 { b"\n" } else { b",\n" })?;
        serde_json::to_writer(&mut *w, &item)?;
    }
    w.write_all(b"\n]")
}

/// The top level, which must be a JSON object (a derived struct would also
/// accept an array of the field values).
struct Document(RawMesh);

impl<'de> Deserialize<'de> for Document {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Document;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(r#"a mesh object {"uv": [[u, v], ...], "cells": [[i, j, k], ...]}"#)
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Document, A::Error> {
                RawMesh::deserialize(de::value::MapAccessDeserializer::new(map)).map(Document)
            }
        }
        d.deserialize_map(V)
    }
}

/// The document's fields. Unknown fields are ignored.
#[derive(Deserialize)]
struct RawMesh {
    uv: List<Uv>,
    cells: List<CellNodes>,
    /// `null` counts as absent.
    #[serde(default)]
    xyz: Option<Count>,
}

/// What a list entry must look like, and how to read it from the JSON value
/// it is; `None` for a value of the wrong shape.
trait Entry {
    type Value;
    const FIELD: &'static str;
    const SHAPE: &'static str;
    fn from_seq<'de, A: SeqAccess<'de>>(seq: A) -> Result<Option<Self::Value>, A::Error>;
}

/// A JSON value that is a number, or `None` for any other value.
struct Number(Option<f64>);
/// A JSON value that is an integer in the range of i64 (`2` or `2.0`), or `None`.
struct Integer(Option<i64>);

/// A `uv` entry: `[u, v]`.
struct Uv;
/// A `cells` entry: node indices; the arity is checked by [`Mesh::from_indices`].
struct CellNodes;

impl Entry for Uv {
    type Value = [f64; 2];
    const FIELD: &'static str = "uv";
    const SHAPE: &'static str = "[u, v] (2 numbers)";
    fn from_seq<'de, A: SeqAccess<'de>>(mut seq: A) -> Result<Option<[f64; 2]>, A::Error> {
        let mut p = [0.0; 2];
        let mut len = 0usize;
        let mut ok = true;
        while let Some(Number(x)) = seq.next_element()? {
            match (x, p.get_mut(len)) {
                (Some(x), Some(slot)) => *slot = x,
                _ => ok = false,
            }
            len += 1;
        }
        Ok((ok && len == 2).then_some(p))
    }
}

impl Entry for CellNodes {
    type Value = RawCell;
    const FIELD: &'static str = "cells";
    const SHAPE: &'static str = "a list of node indices (integers)";
    fn from_seq<'de, A: SeqAccess<'de>>(mut seq: A) -> Result<Option<RawCell>, A::Error> {
        let mut cell = RawCell::default();
        let mut ok = true;
        while let Some(Integer(i)) = seq.next_element()? {
            match i {
                Some(i) => cell.push(i),
                None => ok = false,
            }
        }
        Ok(ok.then_some(cell))
    }
}

/// Accepts any JSON value: `Some` when it is an array that `T` reads, `None`
/// for anything else, so that the list can name the index of a bad entry.
struct Lenient<T: Entry>(Option<T::Value>);

/// Skips a value the caller has no use for.
fn drain_map<'de, A: MapAccess<'de>>(mut map: A) -> Result<(), A::Error> {
    while map.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
    Ok(())
}

/// The visitor methods for JSON values of the wrong kind: each gives `None`.
macro_rules! reject_other_values {
    ($out:expr) => {
        fn visit_bool<E: de::Error>(self, _: bool) -> Result<Self::Value, E> {
            Ok($out)
        }
        fn visit_str<E: de::Error>(self, _: &str) -> Result<Self::Value, E> {
            Ok($out)
        }
        fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok($out)
        }
        fn visit_none<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok($out)
        }
        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
            drain_map(map)?;
            Ok($out)
        }
    };
}

impl<'de, T: Entry> Deserialize<'de> for Lenient<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Entry> Visitor<'de> for V<T> {
            type Value = Lenient<T>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(T::SHAPE)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Self::Value, A::Error> {
                T::from_seq(seq).map(Lenient)
            }
            fn visit_i64<E: de::Error>(self, _: i64) -> Result<Self::Value, E> {
                Ok(Lenient(None))
            }
            fn visit_u64<E: de::Error>(self, _: u64) -> Result<Self::Value, E> {
                Ok(Lenient(None))
            }
            fn visit_f64<E: de::Error>(self, _: f64) -> Result<Self::Value, E> {
                Ok(Lenient(None))
            }
            reject_other_values!(Lenient(None));
        }
        d.deserialize_any(V(PhantomData))
    }
}

/// Reads a number (any JSON value; `None` unless it is a number) for [`Number`].
struct NumberVisitor;
impl<'de> Visitor<'de> for NumberVisitor {
    type Value = Number;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a number")
    }
    fn visit_i64<E: de::Error>(self, x: i64) -> Result<Number, E> {
        Ok(Number(Some(x as f64)))
    }
    fn visit_u64<E: de::Error>(self, x: u64) -> Result<Number, E> {
        Ok(Number(Some(x as f64)))
    }
    fn visit_f64<E: de::Error>(self, x: f64) -> Result<Number, E> {
        Ok(Number(Some(x)))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Number, A::Error> {
        while seq.next_element::<IgnoredAny>()?.is_some() {}
        Ok(Number(None))
    }
    reject_other_values!(Number(None));
}

impl<'de> Deserialize<'de> for Number {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NumberVisitor)
    }
}

/// Reads an integer (any JSON value; `None` unless it is an integer in i64).
struct IntegerVisitor;
impl<'de> Visitor<'de> for IntegerVisitor {
    type Value = Integer;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an integer")
    }
    fn visit_i64<E: de::Error>(self, x: i64) -> Result<Integer, E> {
        Ok(Integer(Some(x)))
    }
    fn visit_u64<E: de::Error>(self, x: u64) -> Result<Integer, E> {
        Ok(Integer(i64::try_from(x).ok()))
    }
    /// `2.0` is the integer 2, as in JSON Schema; `2.5` is not an integer.
    fn visit_f64<E: de::Error>(self, x: f64) -> Result<Integer, E> {
        let integral = x.fract() == 0.0 && x >= i64::MIN as f64 && x < i64::MAX as f64;
        Ok(Integer(integral.then_some(x as i64)))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Integer, A::Error> {
        while seq.next_element::<IgnoredAny>()?.is_some() {}
        Ok(Integer(None))
    }
    reject_other_values!(Integer(None));
}

impl<'de> Deserialize<'de> for Integer {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(IntegerVisitor)
    }
}

/// A top-level array of entries; a bad entry is reported by its index, e.g.
/// "uv[3] must be [u, v] (2 numbers)".
struct List<T: Entry>(Vec<T::Value>);

impl<'de, T: Entry> Deserialize<'de> for List<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Entry> Visitor<'de> for V<T> {
            type Value = List<T>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "`{}`: an array of {}", T::FIELD, T::SHAPE)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<List<T>, A::Error> {
                let mut out = Vec::new();
                while let Some(Lenient(entry)) = seq.next_element::<Lenient<T>>()? {
                    match entry {
                        Some(e) => out.push(e),
                        None => {
                            return Err(de::Error::custom(format!(
                                "{}[{}] must be {}",
                                T::FIELD,
                                out.len(),
                                T::SHAPE
                            )));
                        }
                    }
                }
                Ok(List(out))
            }
        }
        d.deserialize_seq(V(PhantomData))
    }
}

/// The length of an array whose entries are not looked at (`xyz`).
struct Count(usize);

impl<'de> Deserialize<'de> for Count {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Count;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("`xyz`: an array of [x, y, z] positions")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Count, A::Error> {
                let mut n = 0;
                while seq.next_element::<IgnoredAny>()?.is_some() {
                    n += 1;
                }
                Ok(Count(n))
            }
        }
        d.deserialize_seq(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::generate::{self, Diagonal};
    use crate::solver::mesh::{Cell, MeshError};
    use crate::solver::surface::Builtin;

    fn json_error(bytes: &[u8]) -> String {
        match decode(bytes).unwrap_err() {
            FormatError::Json(m) => m,
            other => panic!("expected a JSON error, got {other}"),
        }
    }

    fn bits(m: &Mesh) -> Vec<[u64; 2]> {
        m.uv.iter()
            .map(|p| [p[0].to_bits(), p[1].to_bits()])
            .collect()
    }

    #[test]
    fn round_trip_is_exact() {
        let s = Builtin::Corkscrew;
        let d = s.domain();
        for m in [
            generate::structured(&d, 7, 5).unwrap(),
            generate::split_triangles(&d, 4, 6, Diagonal::MainDiagonal).unwrap(),
            generate::delaunay(&d, 300, 4).unwrap(),
        ] {
            let bytes = encode(&m, &s);
            let back = decode(&bytes).unwrap();
            assert_eq!(bits(&back), bits(&m));
            assert_eq!(back.cells, m.cells);
            // the streamed writer gives the same bytes
            let mut streamed = Vec::new();
            encode_to(&m, &s, &mut streamed).unwrap();
            assert_eq!(streamed, bytes);
        }
    }

    #[test]
    fn output_is_json_with_positions_from_the_surface() {
        let s = Builtin::MonkeySaddle;
        let m = generate::split_triangles(&s.domain(), 3, 3, Diagonal::AntiDiagonal).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&encode(&m, &s)).unwrap();
        let xyz = v["xyz"].as_array().unwrap();
        assert_eq!(xyz.len(), m.uv.len());
        for (p, x) in m.uv.iter().zip(xyz) {
            let want = s.position(p[0], p[1]);
            let got: Vec<f64> = x
                .as_array()
                .unwrap()
                .iter()
                .map(|c| c.as_f64().unwrap())
                .collect();
            assert_eq!(got, want);
        }
        assert_eq!(v["cells"][0], serde_json::json!([0, 3, 1]));
        assert_eq!(v["uv"][8], serde_json::json!([1.0, 1.0]));
    }

    #[test]
    fn extra_fields_ignored_xyz_optional() {
        let m = decode(
            br#"{"meta": {"by": "someone"}, "uv": [[0, 0], [1, 0], [0.5, 1e-3]],
                 "cells": [[0, 1, 2]], "version": 2}"#,
        )
        .unwrap();
        assert_eq!(m.uv, vec![[0.0, 0.0], [1.0, 0.0], [0.5, 1e-3]]);
        assert_eq!(m.cells, vec![Cell::Tri([0, 1, 2])]);
        let integral = br#"{"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, 1.0, 2e0]]}"#;
        assert_eq!(decode(integral).unwrap().cells, vec![Cell::Tri([0, 1, 2])]);
        let with_xyz = br#"{"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, 1, 2]],
                           "xyz": [[0, 0, 0], [1, 0, 0], null]}"#;
        assert_eq!(decode(with_xyz).unwrap().uv.len(), 3);
        let null_xyz = br#"{"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, 1, 2]], "xyz": null}"#;
        assert!(decode(null_xyz).is_ok());
        // a number beyond f64 is a parse error, not infinity
        let huge = decode(br#"{"uv": [[1e400, 0], [1, 0], [0, 1]], "cells": [[0, 1, 2]]}"#);
        assert_eq!(
            huge.unwrap_err(),
            FormatError::Json("number out of range at line 1 column 14".into())
        );
    }

    #[test]
    fn bad_inputs_are_named() {
        assert_eq!(
            json_error(br#"{"uv": [[0, 0]]}"#),
            "missing field `cells` at line 1 column 16"
        );
        assert_eq!(
            decode(br#"{"uv": [[0, 0]]}"#).unwrap_err().to_string(),
            "mesh JSON: missing field `cells` at line 1 column 16"
        );
        assert!(json_error(br#"{"cells": []}"#).starts_with("missing field `uv`"));
        assert_eq!(
            json_error(br#"{"uv": [[0, 0], [1, 0], [0, 1], [1, 1, 2]], "cells": []}"#),
            "uv[3] must be [u, v] (2 numbers) at line 1 column 42"
        );
        for bad in [
            r#"[1]"#,
            r#"[0, "1"]"#,
            r#"[0, null]"#,
            r#"{"u": 0, "v": 1}"#,
            r#"0.5"#,
            r#"[[0], [1]]"#,
        ] {
            let doc = format!(r#"{{"uv": [[0, 0], {bad}], "cells": []}}"#);
            assert!(
                json_error(doc.as_bytes()).starts_with("uv[1] must be [u, v] (2 numbers)"),
                "{bad}"
            );
        }
        for bad in [
            r#"[0, 1, 2.5]"#,
            r#"[0, "1", 2]"#,
            r#"3"#,
            r#"[0, 1, 1e30]"#,
        ] {
            let doc = format!(r#"{{"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, 1, 2], {bad}]}}"#);
            assert!(
                json_error(doc.as_bytes())
                    .starts_with("cells[1] must be a list of node indices (integers)"),
                "{bad}"
            );
        }
        assert_eq!(
            decode(br#"{"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, 1, 2, 0, 1]]}"#).unwrap_err(),
            FormatError::Mesh(MeshError::CellArity { cell: 0, len: 5 })
        );
        assert_eq!(
            decode(br#"{"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, 1, 2], [0, 2, 3]]}"#)
                .unwrap_err(),
            FormatError::Mesh(MeshError::IndexOutOfRange {
                cell: 1,
                index: 3,
                nodes: 3
            })
        );
        assert_eq!(
            decode(br#"{"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, -1, 2]]}"#).unwrap_err(),
            FormatError::Mesh(MeshError::IndexOutOfRange {
                cell: 0,
                index: -1,
                nodes: 3
            })
        );
        assert_eq!(
            decode(
                br#"{"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, 1, 2]], "xyz": [[0, 0, 0]]}"#
            )
            .unwrap_err(),
            FormatError::XyzLength { xyz: 1, nodes: 3 }
        );
        assert_eq!(
            decode(
                br#"{"uv": [[0, 0], [1, 0], [0, 1]], "cells": [[0, 1, 2]], "xyz": [[0, 0, 0]]}"#
            )
            .unwrap_err()
            .to_string(),
            "mesh JSON: xyz has 1 entries but uv has 3 nodes (one [x, y, z] per node)"
        );
        assert_eq!(
            json_error(b"solid cube\nfacet normal 0 0 1"),
            "expected value at line 1 column 1"
        );
        assert!(json_error(b"").starts_with("EOF while parsing"));
        assert!(
            json_error(br#"{"uv": [[0, 0]], "cells": [[0, 0, 0]]} trailing"#)
                .starts_with("trailing characters")
        );
        assert!(json_error(b"[1, 2]").contains("expected a mesh object"));
        assert!(json_error(br#"{"uv": 5, "cells": []}"#).contains("`uv`: an array of"));
        assert!(json_error(br#"{"uv": [], "cells": [], "xyz": 1}"#).contains("`xyz`"));
        assert!(json_error(br#"{"uv": [[NaN, 0]], "cells": []}"#).starts_with("non-finite number"));
        assert!(
            json_error(br#"{"uv": [[0, -Infinity]], "cells": []}"#)
                .starts_with("non-finite number")
        );
    }
}
