//! The vector back end: a [`Scene`] as an SVG document (polygons as
//! `<polygon>`, text as `<text>` in a monospace font).

use std::fmt::Write;

use super::scene::{Rgb, Scene, Shape};

fn hex(c: Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The scene as SVG text.
pub fn svg(scene: &Scene) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">"#,
        w = scene.width,
        h = scene.height
    );
    let _ = writeln!(
        out,
        r#"<rect width="100%" height="100%" fill="{}"/>"#,
        hex(scene.background)
    );
    for shape in &scene.shapes {
        match shape {
            Shape::Polygon {
                points,
                fill,
                stroke,
            } => {
                if points.len() < 2 || points.iter().flatten().any(|c| !c.is_finite()) {
                    continue;
                }
                let pts: Vec<String> = points
                    .iter()
                    .map(|p| format!("{:.2},{:.2}", p[0], p[1]))
                    .collect();
                let fill = fill.map_or("none".to_string(), hex);
                let stroke = match stroke {
                    Some((c, w)) => format!(r#" stroke="{}" stroke-width="{w:.2}""#, hex(*c)),
                    None => String::new(),
                };
                let _ = writeln!(
                    out,
                    r#"<polygon points="{}" fill="{fill}"{stroke} stroke-linejoin="round"/>"#,
                    pts.join(" ")
                );
            }
            Shape::Rect { x, y, w, h, fill } => {
                let _ = writeln!(
                    out,
                    r#"<rect x="{x:.2}" y="{y:.2}" width="{w:.2}" height="{h:.2}" fill="{}"/>"#,
                    hex(*fill)
                );
            }
            Shape::Text {
                x,
                y,
                scale,
                text,
                colour,
            } => {
                // the bitmap font's cap height is 7 font pixels
                let size = 8.0 * scale;
                let _ = writeln!(
                    out,
                    r#"<text x="{x:.2}" y="{:.2}" font-family="monospace" font-size="{size:.1}" fill="{}">{}</text>"#,
                    y + 7.0 * scale,
                    hex(*colour),
                    escape(text)
                );
            }
        }
    }
    out.push_str("</svg>\n");
    out
}
