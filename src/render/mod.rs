//! Pictures of meshes: PNG (tiny-skia) and SVG, pure and synchronous (bytes
//! in memory, no I/O), so that the CLI and the HTTP preview route share them.
//!
//! Two views:
//! - `parameter`: the cells in the (u, v) parameter domain, filled by colour,
//!   their edges drawn;
//! - `surface`: the cells on the surface x(u, v) in an orthographic 3-D view,
//!   hidden surfaces removed by depth order (painter's algorithm: cells sorted
//!   by the depth of their centroid, far ones drawn first), lightly shaded by
//!   the angle between the cell normal and the view direction.
//!
//! Two colourings, each with a colour bar:
//! - `quality`: each cell's mean deviation from orthogonality (the paper's
//!   metric of Tables 1 and 2: |θ − 90°| for quad corners, |θ − 60°| for
//!   triangle corners), on a fixed blue → red scale from 0° to 45° (45° and
//!   more are red), so that pictures of different meshes compare;
//! - `curvature`: the mean over the cell's nodes of the Gaussian curvature
//!   K = (LN − M²)/(EG − F²) (see [`crate::solver::metric::gaussian_curvature`]),
//!   on a blue → red scale symmetric about 0 from −max |K| to max |K| of the
//!   mesh, by the square root of |K| (so that moderate curvature shows beside
//!   a peak).
//!
//! A picture is made of one or more panels side by side ([`Panel`]), each
//! with a caption (its label and the mesh's mean/std deviation and folded
//! cells) and its own colour bar; the paper's figures are two panels,
//! initial beside adapted.

pub mod font;
pub mod raster;
pub mod scene;
pub mod svg;

use std::fmt;
use std::str::FromStr;

use crate::solver::metric::gaussian_curvature_at_nodes;
use crate::solver::quality::{self, QualitySummary};
use crate::solver::vec3::{cross, dot, sub};
use crate::solver::{Mesh, Surface};
use scene::{Frame, Rgb, Scene, Shape};

/// Smallest and largest picture side, pixels.
pub const MIN_SIDE: u32 = 64;
pub const MAX_SIDE: u32 = 4096;

/// The default picture size.
pub const DEFAULT_SIZE: Size = Size {
    width: 800,
    height: 600,
};

/// Upper end of the quality colour scale, degrees.
pub const QUALITY_SCALE_MAX_DEG: f64 = 45.0;

/// Why a picture could not be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RenderError {
    #[error(
        "picture size {width}x{height} is out of range: each side must be {MIN_SIDE} to {MAX_SIDE} pixels"
    )]
    Size { width: u32, height: u32 },
    #[error("size '{0}' is not WIDTHxHEIGHT (for example 800x600)")]
    SizeSyntax(String),
    #[error("unknown view '{0}' (parameter, surface)")]
    View(String),
    #[error("unknown colouring '{0}' (quality, curvature)")]
    Colour(String),
    #[error("the mesh has no cell to draw")]
    Empty,
    #[error("the surface is not finite at the mesh's nodes")]
    NotFinite,
    #[error("PNG encoding failed: {0}")]
    Encode(String),
}

/// Where the mesh is drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum View {
    /// Cells in the (u, v) parameter domain.
    Parameter,
    /// Cells on the surface, 3-D orthographic view.
    #[default]
    Surface,
}

impl FromStr for View {
    type Err = RenderError;
    fn from_str(s: &str) -> Result<Self, RenderError> {
        match s {
            "parameter" => Ok(View::Parameter),
            "surface" => Ok(View::Surface),
            _ => Err(RenderError::View(s.to_string())),
        }
    }
}

/// What the cell colours show.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ColorBy {
    /// Mean deviation from orthogonality per cell.
    #[default]
    Quality,
    /// Gaussian curvature.
    Curvature,
}

impl FromStr for ColorBy {
    type Err = RenderError;
    fn from_str(s: &str) -> Result<Self, RenderError> {
        match s {
            "quality" => Ok(ColorBy::Quality),
            "curvature" => Ok(ColorBy::Curvature),
            _ => Err(RenderError::Colour(s.to_string())),
        }
    }
}

/// A picture size in pixels, each side in [`MIN_SIDE`]..=[`MAX_SIDE`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    pub width: u32,
    pub height: u32,
}

impl Size {
    pub fn new(width: u32, height: u32) -> Result<Size, RenderError> {
        let ok = |s: u32| (MIN_SIDE..=MAX_SIDE).contains(&s);
        if ok(width) && ok(height) {
            Ok(Size { width, height })
        } else {
            Err(RenderError::Size { width, height })
        }
    }
}

impl FromStr for Size {
    type Err = RenderError;
    /// `WIDTHxHEIGHT`, e.g. `800x600`.
    fn from_str(s: &str) -> Result<Self, RenderError> {
        let bad = || RenderError::SizeSyntax(s.to_string());
        let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
        let parse = |t: &str| {
            if t.is_empty() || !t.bytes().all(|b| b.is_ascii_digit()) {
                return Err(bad());
            }
            // more digits than fit are out of range, not malformed
            Ok(t.parse::<u32>().unwrap_or(u32::MAX))
        };
        Size::new(parse(w)?, parse(h)?)
    }
}

impl fmt::Display for Size {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// One mesh to draw, with its label.
pub struct Panel<'a> {
    pub mesh: &'a Mesh,
    pub surface: &'a dyn Surface,
    pub view: View,
    pub color: ColorBy,
    /// Shown before the quality numbers in the caption (may be empty).
    pub label: String,
}

/// Options of a single-mesh picture.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Options {
    pub view: View,
    pub color: ColorBy,
    pub size: Option<Size>,
    /// Caption label (default: none, only the numbers).
    pub label: String,
}

/// A PNG of one mesh.
pub fn render_png(
    mesh: &Mesh,
    surface: &dyn Surface,
    opts: &Options,
) -> Result<Vec<u8>, RenderError> {
    raster::png(&single(mesh, surface, opts)?)
}

/// An SVG of one mesh.
pub fn render_svg(
    mesh: &Mesh,
    surface: &dyn Surface,
    opts: &Options,
) -> Result<String, RenderError> {
    Ok(svg::svg(&single(mesh, surface, opts)?))
}

fn single(mesh: &Mesh, surface: &dyn Surface, opts: &Options) -> Result<Scene, RenderError> {
    let panel = Panel {
        mesh,
        surface,
        view: opts.view,
        color: opts.color,
        label: opts.label.clone(),
    };
    compose(&[panel], None, opts.size.unwrap_or(DEFAULT_SIZE))
}

/// A PNG of panels side by side under an optional title (the figures).
pub fn panels_png(
    panels: &[Panel],
    title: Option<&str>,
    size: Size,
) -> Result<Vec<u8>, RenderError> {
    raster::png(&compose(panels, title, size)?)
}

/// Lays out panels side by side, each in an equal share of the width.
pub fn compose(panels: &[Panel], title: Option<&str>, size: Size) -> Result<Scene, RenderError> {
    let size = Size::new(size.width, size.height)?;
    if panels.is_empty() {
        return Err(RenderError::Empty);
    }
    let mut scene = Scene::new(size.width, size.height);
    let (w, h) = (size.width as f64, size.height as f64);
    let s = text_scale(w / panels.len() as f64, h);
    let mut top = 0.0;
    if let Some(t) = title {
        scene.text_centred(w / 2.0, 6.0, s, t);
        top = 7.0 * s + 12.0;
    }
    let pw = w / panels.len() as f64;
    for (k, p) in panels.iter().enumerate() {
        let frame = Frame {
            x: k as f64 * pw,
            y: top,
            w: pw,
            h: (h - top).max(1.0),
        };
        draw_panel(&mut scene, frame, p)?;
    }
    Ok(scene)
}

/// Font pixel size for a panel of this size.
fn text_scale(w: f64, h: f64) -> f64 {
    if w.min(h) >= 360.0 { 2.0 } else { 1.0 }
}

/// The blue → red colour of `t` in [0, 1] (a diverging scale: blue,
/// light blue, pale yellow, orange, red; interpolated linearly in sRGB).
pub fn colour_map(t: f64) -> Rgb {
    const STOPS: [Rgb; 7] = [
        [49, 54, 149],
        [69, 117, 180],
        [145, 191, 219],
        [255, 255, 191],
        [252, 141, 89],
        [215, 48, 39],
        [165, 0, 38],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |k: usize| (a[k] as f64 + f * (b[k] as f64 - a[k] as f64)).round() as u8;
    [mix(0), mix(1), mix(2)]
}

fn shade(c: Rgb, f: f64) -> Rgb {
    let f = f.clamp(0.0, 1.0);
    [
        (c[0] as f64 * f).round() as u8,
        (c[1] as f64 * f).round() as u8,
        (c[2] as f64 * f).round() as u8,
    ]
}

/// A number for a colour-bar label: at most 3 significant digits.
pub fn label_number(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return "0".into();
    }
    let a = x.abs();
    if !(1e-3..1e4).contains(&a) {
        return format!("{x:.1E}");
    }
    let decimals = (2 - a.log10().floor() as i32).clamp(0, 4) as usize;
    let s = format!("{x:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The caption numbers of a mesh: mean/std deviation and folded cells.
pub fn caption(label: &str, q: &QualitySummary) -> String {
    let numbers = format!(
        "MEAN {:.1}° STD {:.1}° FOLDED {}",
        q.mean_deviation_deg, q.std_deviation_deg, q.folded_cells
    );
    if label.is_empty() {
        numbers
    } else {
        format!("{label}: {numbers}")
    }
}

/// How a value maps to a position on the colour scale, [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
enum Scale {
    /// lo → 0, hi → 1.
    Linear { lo: f64, hi: f64 },
    /// −m → 0, 0 → ½, m → 1, by the square root of |value| / m: Gaussian
    /// curvature is often large at a few points only (the monkey saddle's
    /// centre), and a linear scale would show the rest as 0.
    SignedSqrt { m: f64 },
}

impl Scale {
    fn position(&self, v: f64) -> f64 {
        match *self {
            Scale::Linear { lo, hi } => (v - lo) / (hi - lo),
            Scale::SignedSqrt { m } => 0.5 + 0.5 * v.signum() * (v.abs() / m).sqrt(),
        }
    }
}

/// The cell values to colour by, their scale and its tick values.
fn cell_values(p: &Panel, per_cell: &[quality::CellQuality]) -> (Vec<f64>, Scale, Vec<f64>) {
    match p.color {
        ColorBy::Quality => {
            let v = per_cell.iter().map(|c| c.mean_deviation_deg).collect();
            let scale = Scale::Linear {
                lo: 0.0,
                hi: QUALITY_SCALE_MAX_DEG,
            };
            (v, scale, vec![0.0, 15.0, 30.0, 45.0])
        }
        ColorBy::Curvature => {
            let k = gaussian_curvature_at_nodes(p.surface, &p.mesh.uv);
            let v: Vec<f64> = p
                .mesh
                .cells
                .iter()
                .map(|c| {
                    let n = c.nodes();
                    n.iter().map(|&i| k[i]).sum::<f64>() / n.len() as f64
                })
                .collect();
            let m = v
                .iter()
                .filter(|x| x.is_finite())
                .fold(0.0f64, |m, x| m.max(x.abs()));
            let m = if m > 1e-12 { m } else { 1.0 };
            (
                v,
                Scale::SignedSqrt { m },
                vec![-m, -m / 4.0, 0.0, m / 4.0, m],
            )
        }
    }
}

const EDGE: Rgb = [35, 35, 35];

/// Draws one panel into `frame`: caption on top, colour bar on the right,
/// the mesh in the rest.
fn draw_panel(scene: &mut Scene, frame: Frame, p: &Panel) -> Result<(), RenderError> {
    if p.mesh.cells.is_empty() {
        return Err(RenderError::Empty);
    }
    let xyz = quality::positions(p.surface, &p.mesh.uv);
    let (summary, per_cell) = quality::evaluate(&p.mesh.cells, &p.mesh.uv, &xyz);
    let s = text_scale(frame.w, frame.h);
    let text = caption(&p.label, &summary);
    // a caption wider than the panel is drawn at the small size
    let cs = if font::width(&text) as f64 * s > frame.w - 8.0 {
        1.0
    } else {
        s
    };
    scene.text_centred(
        frame.x + frame.w / 2.0,
        frame.y + 4.0 + (s - cs) * 3.5,
        cs,
        &text,
    );
    let head = 7.0 * s + 10.0;
    let bar_w = 14.0 * s / 2.0 + 6.0;
    let labels_w = 6.0 * 6.0 * s;
    let side = bar_w + labels_w + 8.0;
    let plot = Frame {
        x: frame.x,
        y: frame.y + head,
        w: (frame.w - side).max(1.0),
        h: (frame.h - head).max(1.0),
    }
    .inset(8.0);
    let (values, scale, ticks) = cell_values(p, &per_cell);
    let colour = |v: f64| colour_map(scale.position(v));
    // average cell size on screen decides the edge width
    let cell_px = (plot.w * plot.h / p.mesh.cells.len() as f64).sqrt();
    let edge_w = (0.07 * cell_px).clamp(0.3, 1.2);
    let drawn = match p.view {
        View::Parameter => {
            let d = p.surface.domain();
            let box_ = plot.fit(d.width() / d.height());
            let to_px = |uv: [f64; 2]| {
                [
                    box_.x + (uv[0] - d.u0) / d.width() * box_.w,
                    box_.y + (d.v1 - uv[1]) / d.height() * box_.h,
                ]
            };
            for (c, v) in p.mesh.cells.iter().zip(&values) {
                scene.shapes.push(Shape::Polygon {
                    points: c.nodes().iter().map(|&i| to_px(p.mesh.uv[i])).collect(),
                    fill: Some(colour(*v)),
                    stroke: Some((EDGE, edge_w)),
                });
            }
            box_
        }
        View::Surface => draw_surface(scene, plot, p, &xyz, &values, &colour, cell_px)?,
    };
    draw_colour_bar(
        scene,
        Frame {
            x: (drawn.x + drawn.w + 8.0 + 4.0 * s).min(frame.x + frame.w - side),
            y: plot.y + plot.h * 0.1,
            w: bar_w,
            h: plot.h * 0.8,
        },
        scale,
        &ticks,
        p.color,
        s,
    );
    Ok(())
}

/// The view direction (towards the viewer) and the screen axes of the
/// orthographic camera: azimuth −55°, elevation 25°.
fn camera() -> ([f64; 3], [f64; 3], [f64; 3]) {
    let (az, el) = ((-55.0f64).to_radians(), 25.0f64.to_radians());
    let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
    let right = [-az.sin(), az.cos(), 0.0];
    let up = [-el.sin() * az.cos(), -el.sin() * az.sin(), el.cos()];
    (d, right, up)
}

fn draw_surface(
    scene: &mut Scene,
    plot: Frame,
    p: &Panel,
    xyz: &[[f64; 3]],
    values: &[f64],
    colour: &dyn Fn(f64) -> Rgb,
    cell_px: f64,
) -> Result<Frame, RenderError> {
    let (d, right, up) = camera();
    // screen coordinates (x right, y up) and depth of every node
    let proj: Vec<[f64; 3]> = xyz
        .iter()
        .map(|x| [dot(*x, right), dot(*x, up), dot(*x, d)])
        .collect();
    let finite: Vec<&[f64; 3]> = proj
        .iter()
        .filter(|q| q.iter().all(|c| c.is_finite()))
        .collect();
    if finite.is_empty() {
        return Err(RenderError::NotFinite);
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for q in &finite {
        x0 = x0.min(q[0]);
        x1 = x1.max(q[0]);
        y0 = y0.min(q[1]);
        y1 = y1.max(q[1]);
    }
    let (sw, sh) = ((x1 - x0).max(1e-12), (y1 - y0).max(1e-12));
    let box_ = plot.fit(sw / sh);
    let scale = box_.w / sw;
    let to_px = |q: [f64; 3]| [box_.x + (q[0] - x0) * scale, box_.y + (y1 - q[1]) * scale];
    // painter's algorithm: far cells first
    let mut order: Vec<(f64, usize)> = p
        .mesh
        .cells
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let n = c.nodes();
            (
                n.iter().map(|&i| proj[i][2]).sum::<f64>() / n.len() as f64,
                k,
            )
        })
        .filter(|(z, _)| z.is_finite())
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    // edges only where cells are big enough on screen to show them apart
    let projected_px = cell_px * (box_.w * box_.h / (plot.w * plot.h)).sqrt();
    let edge = (projected_px >= 4.0).then(|| (EDGE, (0.06 * projected_px).clamp(0.25, 1.0)));
    for (_, k) in order {
        let c = &p.mesh.cells[k];
        let n = c.nodes();
        let normal = if n.len() == 4 {
            cross(sub(xyz[n[2]], xyz[n[0]]), sub(xyz[n[3]], xyz[n[1]]))
        } else {
            cross(sub(xyz[n[1]], xyz[n[0]]), sub(xyz[n[2]], xyz[n[0]]))
        };
        let len = dot(normal, normal).sqrt();
        let lambert = if len > 0.0 {
            (dot(normal, d) / len).abs()
        } else {
            1.0
        };
        let fill = shade(colour(values[k]), 0.62 + 0.38 * lambert);
        scene.shapes.push(Shape::Polygon {
            points: n.iter().map(|&i| to_px(proj[i])).collect(),
            fill: Some(fill),
            // a hairline of the fill colour closes the anti-aliasing seams
            stroke: Some(edge.unwrap_or((fill, 0.5))),
        });
    }
    Ok(box_)
}

fn draw_colour_bar(
    scene: &mut Scene,
    bar: Frame,
    scale: Scale,
    ticks: &[f64],
    color: ColorBy,
    s: f64,
) {
    let steps = 64;
    let bw = bar.w - 6.0;
    for k in 0..steps {
        let t0 = k as f64 / steps as f64;
        scene.shapes.push(Shape::Rect {
            x: bar.x,
            y: bar.y + bar.h * (1.0 - t0 - 1.0 / steps as f64),
            w: bw,
            h: bar.h / steps as f64 + 0.5,
            fill: colour_map(t0 + 0.5 / steps as f64),
        });
    }
    scene.shapes.push(Shape::Polygon {
        points: vec![
            [bar.x, bar.y],
            [bar.x + bw, bar.y],
            [bar.x + bw, bar.y + bar.h],
            [bar.x, bar.y + bar.h],
        ],
        fill: None,
        stroke: Some((EDGE, 1.0)),
    });
    let heading = match color {
        ColorBy::Quality => "DEV°",
        ColorBy::Curvature => "K",
    };
    scene.text(bar.x, bar.y - 7.0 * s - 4.0 * s - 6.0, s, heading);
    for &t in ticks {
        let at = scale.position(t);
        let y = bar.y + bar.h * (1.0 - at);
        scene.shapes.push(Shape::Rect {
            x: bar.x + bw,
            y: y - 0.5,
            w: 4.0,
            h: 1.0,
            fill: EDGE,
        });
        let mut label = label_number(t);
        if color == ColorBy::Quality && at >= 1.0 {
            label.push('+');
        }
        scene.text(bar.x + bw + 6.0, y - 3.5 * s, s, label);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::generate;
    use crate::solver::surface::Builtin;

    fn decode(png: &[u8]) -> tiny_skia::Pixmap {
        tiny_skia::Pixmap::decode_png(png).expect("a valid PNG")
    }

    fn distinct_colours(pm: &tiny_skia::Pixmap) -> usize {
        let mut set = std::collections::HashSet::new();
        for p in pm.pixels() {
            set.insert((p.red() >> 3, p.green() >> 3, p.blue() >> 3));
        }
        set.len()
    }

    #[test]
    fn size_parses_and_is_bounded() {
        assert_eq!(
            "800x600".parse::<Size>().unwrap(),
            Size {
                width: 800,
                height: 600
            }
        );
        assert!(matches!(
            "8x600".parse::<Size>(),
            Err(RenderError::Size { .. })
        ));
        assert!(matches!(
            "5000x600".parse::<Size>(),
            Err(RenderError::Size { .. })
        ));
        assert!(matches!(
            "99999999999x600".parse::<Size>(),
            Err(RenderError::Size { .. })
        ));
        for bad in ["", "800", "x600", "800x", "-800x600", "800x600x2", "a x b"] {
            assert!(
                matches!(bad.parse::<Size>(), Err(RenderError::SizeSyntax(_))),
                "{bad}"
            );
        }
        assert!("sideways".parse::<View>().is_err());
        assert!("rainbow".parse::<ColorBy>().is_err());
    }

    #[test]
    fn colour_map_runs_blue_to_red() {
        let (b, r) = (colour_map(0.0), colour_map(1.0));
        assert!(b[2] > b[0] && r[0] > r[2]);
        assert_eq!(colour_map(f64::NAN), r);
        assert_eq!(label_number(0.002), "0.002");
        assert_eq!(label_number(-12.5), "-12.5");
        assert_eq!(label_number(45.0), "45");
        assert_eq!(label_number(12345.0), "1.2E4");
    }

    /// Every view and colouring gives a PNG of the asked size that is not
    /// blank: many colours, blue and red both present for the corkscrew grid.
    #[test]
    fn png_has_the_size_and_is_not_blank() {
        let s = Builtin::Corkscrew;
        let mesh = generate::structured(&s.domain(), 21, 11).unwrap();
        for view in [View::Parameter, View::Surface] {
            for color in [ColorBy::Quality, ColorBy::Curvature] {
                let opts = Options {
                    view,
                    color,
                    size: Some(Size::new(320, 240).unwrap()),
                    label: "TEST".into(),
                };
                let pm = decode(&render_png(&mesh, &s, &opts).unwrap());
                assert_eq!((pm.width(), pm.height()), (320, 240));
                let n = distinct_colours(&pm);
                assert!(n > 20, "{view:?} {color:?}: only {n} colours");
                let non_white = pm
                    .pixels()
                    .iter()
                    .filter(|p| p.red() < 240 || p.green() < 240 || p.blue() < 240)
                    .count();
                assert!(
                    // the corkscrew is tall and thin: a twentieth of the picture
                    non_white > 320 * 240 / 20,
                    "{view:?} {color:?}: mostly blank"
                );
            }
        }
    }

    /// The quality colours follow the numbers: a uniform plane grid is all
    /// 0° (blue), the sheared corkscrew grid has warm cells.
    #[test]
    fn quality_colours_follow_the_metric() {
        let warm = |pm: &tiny_skia::Pixmap| {
            pm.pixels()
                .iter()
                .filter(|p| p.red() > 180 && p.blue() < 120)
                .count()
        };
        let opts = Options {
            view: View::Parameter,
            size: Some(Size::new(300, 300).unwrap()),
            ..Options::default()
        };
        let plane = generate::structured(&Builtin::Plane.domain(), 11, 11).unwrap();
        let cork = generate::structured(&Builtin::Corkscrew.domain(), 21, 11).unwrap();
        let a = decode(&render_png(&plane, &Builtin::Plane, &opts).unwrap());
        let b = decode(&render_png(&cork, &Builtin::Corkscrew, &opts).unwrap());
        // the colour bar has some warm pixels in both
        assert!(warm(&b) > warm(&a) + 2000, "{} vs {}", warm(&b), warm(&a));
    }

    #[test]
    fn svg_has_a_polygon_per_cell() {
        let s = Builtin::MonkeySaddle;
        let mesh = generate::split_triangles(&s.domain(), 5, 5, Default::default()).unwrap();
        let svg = render_svg(&mesh, &s, &Options::default()).unwrap();
        assert!(svg.starts_with("<svg"));
        assert!(svg.trim_end().ends_with("</svg>"));
        // 32 cells and the colour bar's frame
        assert_eq!(svg.matches("<polygon").count(), 33);
        assert!(svg.contains("MEAN"));
    }

    #[test]
    fn panels_lay_out_side_by_side() {
        let s = Builtin::Table;
        let mesh = generate::structured(&s.domain(), 9, 9).unwrap();
        let panel = |label: &str| Panel {
            mesh: &mesh,
            surface: &s,
            view: View::Surface,
            color: ColorBy::Quality,
            label: label.into(),
        };
        let scene = compose(
            &[panel("INITIAL"), panel("ADAPTED")],
            Some("TITLE"),
            Size::new(900, 400).unwrap(),
        )
        .unwrap();
        let captions: Vec<f64> = scene
            .shapes
            .iter()
            .filter_map(|sh| match sh {
                Shape::Text { x, text, .. } if text.contains("MEAN") => Some(*x),
                _ => None,
            })
            .collect();
        assert_eq!(captions.len(), 2);
        assert!(captions[0] < 450.0 && captions[1] >= 450.0);
        assert!(compose(&[], None, DEFAULT_SIZE).is_err());
    }
}
