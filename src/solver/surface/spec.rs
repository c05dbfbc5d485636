//! A serialisable description of a surface: a built-in one by name, or a
//! user-defined one from expressions (see [`super::expr`] for their grammar).
//!
//! JSON forms:
//!
//! ```json
//! {"kind": "builtin", "name": "corkscrew"}
//! {"kind": "explicit", "f": "x^3-3*x^2*y", "domain": [-1, 1, -1, 1]}
//! {"kind": "parametric", "x": "cos(u)", "y": "sin(u)", "z": "v",
//!  "domain": [0, 6.283185307179586, 0, 2], "periodic_u": true}
//! {"kind": "nurbs", "degree": [2, 1], "knots_u": [0, 0, 0, 1, 1, 1],
//!  "knots_v": [0, 0, 1, 1], "control_points": [[[1, 0, 0], [1, 0, 1]],
//!  [[1, 1, 0], [1, 1, 1]], [[0, 1, 0], [0, 1, 1]]],
//!  "weights": [[1, 1], [0.7071067811865476, 0.7071067811865476], [1, 1]]}
//! ```
//!
//! `domain` is `[u0, u1, v0, v1]`; `periodic_u` and `periodic_v` default to
//! false. Unknown fields are rejected (serde honours `deny_unknown_fields` on an
//! internally tagged enum; the `kind` tag itself is accepted), so a misspelt
//! field such as `"periodic"` is an error rather than silently ignored.

use serde::{Deserialize, Serialize};

use super::nurbs::NurbsSpec;
use super::{Builtin, Domain, ExplicitSurface, ParametricSurface, Surface, SurfaceError};

/// Which surface to mesh, as read from a request or a configuration file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SurfaceSpec {
    /// A surface of the built-in catalog, by name (`-` and `_` are interchangeable).
    Builtin { name: String },
    /// The graph z = f(u, v) over `domain = [u0, u1, v0, v1]`.
    Explicit { f: String, domain: [f64; 4] },
    /// x(u, v) = (x, y, z) over `domain = [u0, u1, v0, v1]`.
    Parametric {
        x: String,
        y: String,
        z: String,
        domain: [f64; 4],
        #[serde(default)]
        periodic_u: bool,
        #[serde(default)]
        periodic_v: bool,
    },
    /// A NURBS or B-spline patch over its knot box (see [`super::nurbs`]).
    Nurbs(NurbsSpec),
}

impl SurfaceSpec {
    /// The spec of a built-in surface (not checked until [`SurfaceSpec::build`]).
    pub fn builtin(name: &str) -> SurfaceSpec {
        SurfaceSpec::Builtin {
            name: name.to_string(),
        }
    }

    /// Builds the surface: looks a built-in up, or parses and checks the
    /// expressions and the domain.
    pub fn build(&self) -> Result<Box<dyn Surface>, SurfaceError> {
        match self {
            SurfaceSpec::Builtin { name } => match Builtin::from_name(name) {
                Some(b) => Ok(Box::new(b)),
                None => Err(SurfaceError::UnknownBuiltin {
                    name: name.clone(),
                    known: Builtin::ALL.map(Builtin::name).join(", "),
                }),
            },
            SurfaceSpec::Explicit { f, domain } => {
                let domain = Domain::from_array(*domain).map_err(SurfaceError::Domain)?;
                Ok(Box::new(ExplicitSurface::new(f, domain)?))
            }
            SurfaceSpec::Parametric {
                x,
                y,
                z,
                domain,
                periodic_u,
                periodic_v,
            } => {
                let domain = Domain::from_array(*domain).map_err(SurfaceError::Domain)?;
                Ok(Box::new(ParametricSurface::new(
                    x,
                    y,
                    z,
                    domain,
                    [*periodic_u, *periodic_v],
                )?))
            }
            SurfaceSpec::Nurbs(nurbs) => Ok(Box::new(nurbs.build()?)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn from_json(s: &str) -> Result<SurfaceSpec, serde_json::Error> {
        serde_json::from_str(s)
    }

    #[test]
    fn json_forms_parse() {
        assert_eq!(
            from_json(r#"{"kind":"builtin","name":"corkscrew"}"#).unwrap(),
            SurfaceSpec::builtin("corkscrew")
        );
        assert_eq!(
            from_json(r#"{"kind":"explicit","f":"x^3-3*x^2*y","domain":[-1,1,-1,1]}"#).unwrap(),
            SurfaceSpec::Explicit {
                f: "x^3-3*x^2*y".into(),
                domain: [-1.0, 1.0, -1.0, 1.0]
            }
        );
        let p = from_json(
            r#"{"kind":"parametric","x":"cos(u)","y":"sin(u)","z":"v",
                "domain":[0,6.283185307179586,0,2],"periodic_u":true}"#,
        )
        .unwrap();
        assert_eq!(
            p,
            SurfaceSpec::Parametric {
                x: "cos(u)".into(),
                y: "sin(u)".into(),
                z: "v".into(),
                domain: [0.0, 2.0 * PI, 0.0, 2.0],
                periodic_u: true,
                periodic_v: false,
            }
        );
        let s = p.build().unwrap();
        assert_eq!(s.periodic(), [true, false]);
        assert_eq!(s.info().name, "parametric");
        assert_eq!(s.info().formula, "x = (cos(u), sin(u), v)");
    }

    #[test]
    fn json_round_trip() {
        let specs = [
            SurfaceSpec::builtin("torus"),
            SurfaceSpec::Explicit {
                f: "sin(x)*cos(y)".into(),
                domain: [0.0, 1.0, -0.5, 0.25],
            },
            SurfaceSpec::Parametric {
                x: "(2 + cos(v))*cos(u)".into(),
                y: "(2 + cos(v))*sin(u)".into(),
                z: "sin(v)".into(),
                domain: [0.0, 2.0 * PI, 0.0, 2.0 * PI],
                periodic_u: true,
                periodic_v: true,
            },
        ];
        for spec in specs {
            let json = serde_json::to_string(&spec).unwrap();
            assert_eq!(from_json(&json).unwrap(), spec, "{json}");
            spec.build().unwrap_or_else(|e| panic!("{json}: {e}"));
        }
        let json = serde_json::to_value(SurfaceSpec::builtin("plane")).unwrap();
        assert_eq!(
            json,
            serde_json::json!({"kind": "builtin", "name": "plane"})
        );
    }

    #[test]
    fn malformed_json_is_rejected() {
        for bad in [
            r#"{"kind":"builtin","name":"plane","extra":1}"#,
            r#"{"kind":"parametric","x":"u","y":"v","z":"0","domain":[0,1,0,1],"periodic":true}"#,
            r#"{"kind":"explicit","f":"u","domain":[0,1,0]}"#,
            r#"{"kind":"explicit","domain":[0,1,0,1]}"#,
            r#"{"kind":"implicit","f":"u"}"#,
            r#"{"name":"plane"}"#,
            r#"{"kind":"explicit","f":3,"domain":[0,1,0,1]}"#,
        ] {
            assert!(from_json(bad).is_err(), "accepted {bad}");
        }
    }

    #[test]
    fn build_errors() {
        match SurfaceSpec::builtin("klein_bottle").build() {
            Err(SurfaceError::UnknownBuiltin { name, known }) => {
                assert_eq!(name, "klein_bottle");
                assert!(known.starts_with("plane, monkey_saddle, "), "{known}");
                assert!(known.contains("corkscrew"));
            }
            other => panic!("{:?}", other.map(|s| s.info())),
        }
        assert!(SurfaceSpec::builtin("monkey-saddle").build().is_ok());

        let explicit = |f: &str, domain| SurfaceSpec::Explicit {
            f: f.into(),
            domain,
        };
        assert!(matches!(
            explicit("u", [1.0, 0.0, 0.0, 1.0]).build(),
            Err(SurfaceError::Domain(_))
        ));
        assert!(matches!(
            explicit("u", [0.0, f64::NAN, 0.0, 1.0]).build(),
            Err(SurfaceError::Domain(_))
        ));
        match explicit("u + * v", [0.0, 1.0, 0.0, 1.0]).build() {
            Err(SurfaceError::Expression {
                field, position, ..
            }) => assert_eq!((field.as_str(), position), ("f", 5)),
            other => panic!("{:?}", other.map(|s| s.info())),
        }
        assert!(matches!(
            explicit("sqrt(u)", [-1.0, 1.0, -1.0, 1.0]).build(),
            Err(SurfaceError::NotFinite { .. })
        ));

        let parametric = |z: &str, periodic_u| SurfaceSpec::Parametric {
            x: "cos(u)".into(),
            y: "sin(u)".into(),
            z: z.into(),
            domain: [0.0, 2.0 * PI, 0.0, 2.0],
            periodic_u,
            periodic_v: false,
        };
        match parametric("v)", false).build() {
            Err(SurfaceError::Expression {
                field,
                position,
                message,
            }) => {
                assert_eq!((field.as_str(), position), ("z", 2));
                assert!(message.contains("unmatched ')'"), "{message}");
            }
            other => panic!("{:?}", other.map(|s| s.info())),
        }
        // the cylinder closes in u; a helix (z grows with u) does not
        assert!(parametric("v", true).build().is_ok());
        assert!(matches!(
            parametric("v + u", true).build(),
            Err(SurfaceError::Domain(m)) if m.contains("periodic in u")
        ));
        assert!(parametric("v + u", false).build().is_ok());
    }
}
