//! A picture as a list of shapes in pixel coordinates, drawn by a raster
//! back end ([`super::raster`]) or written as SVG ([`super::svg`]).
//!
//! Geometry is f64 up to here; the raster back end converts to f32 (what
//! tiny-skia draws with) at the last step.

/// An sRGB colour.
pub type Rgb = [u8; 3];

/// One shape, drawn in list order (later shapes cover earlier ones).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// A closed polygon, filled, with an optional outline (colour, width).
    Polygon {
        points: Vec<[f64; 2]>,
        fill: Option<Rgb>,
        stroke: Option<(Rgb, f64)>,
    },
    /// An axis-aligned filled rectangle.
    Rect {
        x: f64,
        y: f64,
        w: f64,
        h: f64,
        fill: Rgb,
    },
    /// A line of text in the built-in font, top-left at (x, y), each font
    /// pixel `scale` pixels wide.
    Text {
        x: f64,
        y: f64,
        scale: f64,
        text: String,
        colour: Rgb,
    },
}

/// A picture: its size in pixels, a background and its shapes.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub width: u32,
    pub height: u32,
    pub background: Rgb,
    pub shapes: Vec<Shape>,
}

impl Scene {
    pub fn new(width: u32, height: u32) -> Scene {
        Scene {
            width,
            height,
            background: [255, 255, 255],
            shapes: Vec::new(),
        }
    }

    pub fn text(&mut self, x: f64, y: f64, scale: f64, text: impl Into<String>) {
        self.shapes.push(Shape::Text {
            x,
            y,
            scale,
            text: text.into(),
            colour: [20, 20, 20],
        });
    }

    /// Text centred horizontally on `cx`.
    pub fn text_centred(&mut self, cx: f64, y: f64, scale: f64, text: &str) {
        let w = super::font::width(text) as f64 * scale;
        self.text(cx - w / 2.0, y, scale, text);
    }
}

/// A rectangle of the picture, in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

impl Frame {
    /// The largest rectangle of aspect `aspect` (width / height) centred in this one.
    pub fn fit(&self, aspect: f64) -> Frame {
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let (w, h) = if self.w / self.h > aspect {
            (self.h * aspect, self.h)
        } else {
            (self.w, self.w / aspect)
        };
        Frame {
            x: self.x + (self.w - w) / 2.0,
            y: self.y + (self.h - h) / 2.0,
            w,
            h,
        }
    }

    /// This frame with `m` pixels taken off every side (never below 1 × 1).
    pub fn inset(&self, m: f64) -> Frame {
        let m = m
            .min((self.w - 1.0) / 2.0)
            .min((self.h - 1.0) / 2.0)
            .max(0.0);
        Frame {
            x: self.x + m,
            y: self.y + m,
            w: self.w - 2.0 * m,
            h: self.h - 2.0 * m,
        }
    }
}
