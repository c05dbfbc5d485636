//! The raster back end: a [`Scene`] drawn with tiny-skia (anti-aliased
//! fills and strokes) and encoded as PNG.

use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use super::RenderError;
use super::font;
use super::scene::{Rgb, Scene, Shape};

fn paint(c: Rgb, anti_alias: bool) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(c[0], c[1], c[2], 255);
    p.anti_alias = anti_alias;
    p
}

/// Draws the scene into a new pixmap.
pub fn draw(scene: &Scene) -> Result<Pixmap, RenderError> {
    let mut pm = Pixmap::new(scene.width, scene.height).ok_or(RenderError::Size {
        width: scene.width,
        height: scene.height,
    })?;
    let [r, g, b] = scene.background;
    pm.fill(Color::from_rgba8(r, g, b, 255));
    let id = Transform::identity();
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
                let mut pb = PathBuilder::new();
                pb.move_to(points[0][0] as f32, points[0][1] as f32);
                for p in &points[1..] {
                    pb.line_to(p[0] as f32, p[1] as f32);
                }
                pb.close();
                let Some(path) = pb.finish() else { continue };
                if let Some(f) = fill {
                    pm.fill_path(&path, &paint(*f, true), FillRule::Winding, id, None);
                }
                if let Some((c, w)) = stroke {
                    let s = Stroke {
                        width: *w as f32,
                        ..Stroke::default()
                    };
                    pm.stroke_path(&path, &paint(*c, true), &s, id, None);
                }
            }
            Shape::Rect { x, y, w, h, fill } => {
                if let Some(rect) = Rect::from_xywh(*x as f32, *y as f32, *w as f32, *h as f32) {
                    pm.fill_rect(rect, &paint(*fill, false), id, None);
                }
            }
            Shape::Text {
                x,
                y,
                scale,
                text,
                colour,
            } => {
                let mut pb = PathBuilder::new();
                for (cx, cy) in font::pixels(text) {
                    if let Some(r) = Rect::from_xywh(
                        (x + cx as f64 * scale) as f32,
                        (y + cy as f64 * scale) as f32,
                        *scale as f32,
                        *scale as f32,
                    ) {
                        pb.push_rect(r);
                    }
                }
                if let Some(path) = pb.finish() {
                    pm.fill_path(&path, &paint(*colour, false), FillRule::Winding, id, None);
                }
            }
        }
    }
    Ok(pm)
}

/// The scene as a PNG file.
pub fn png(scene: &Scene) -> Result<Vec<u8>, RenderError> {
    draw(scene)?
        .encode_png()
        .map_err(|e| RenderError::Encode(e.to_string()))
}
