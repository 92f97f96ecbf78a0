//! Drawing one frame: water, mouth, food, targets, the arm coloured by muscle activation,
//! a caption and a legend. Generic over the plotters backend, so the same code writes the
//! bitmap frames and the SVG still.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::colormap::{self, activation};
use crate::episode::{Frame, Setting};

/// The part of the world a frame shows, in scene units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Left edge.
    pub x0: f64,
    /// Right edge.
    pub x1: f64,
    /// Bottom edge.
    pub y0: f64,
    /// Top edge.
    pub y1: f64,
}

/// Height of the caption band at scale 1, in pixels.
pub const CAPTION_PX: u32 = 56;

/// Maps scene coordinates to pixels: equal scales on both axes (the arm keeps its shape),
/// y up.
#[derive(Debug, Clone, Copy)]
struct View {
    bounds: Bounds,
    scale: f64,
    left: f64,
    top: f64,
    /// Pixel size of one nominal pixel (2 when drawing at twice the size to antialias).
    px: f64,
}

impl View {
    fn new(bounds: Bounds, width: u32, height: u32, px: f64) -> View {
        let top = CAPTION_PX as f64 * px;
        let (w, h) = (width as f64, height as f64 - top);
        let scale = (w / (bounds.x1 - bounds.x0)).min(h / (bounds.y1 - bounds.y0));
        let left = (w - scale * (bounds.x1 - bounds.x0)) / 2.0;
        let top = top + (h - scale * (bounds.y1 - bounds.y0)) / 2.0;
        View {
            bounds,
            scale,
            left,
            top,
            px,
        }
    }

    fn at(&self, p: [f64; 2]) -> (i32, i32) {
        let x = self.left + (p[0] - self.bounds.x0) * self.scale;
        let y = self.top + (self.bounds.y1 - p[1]) * self.scale;
        (x.round() as i32, y.round() as i32)
    }

    /// A length of `n` nominal pixels.
    fn len(&self, n: f64) -> u32 {
        (n * self.px).round().max(1.0) as u32
    }

    fn font(&self, size: f64, bold: bool) -> TextStyle<'static> {
        let style = if bold {
            FontStyle::Bold
        } else {
            FontStyle::Normal
        };
        FontDesc::new(FontFamily::SansSerif, size * self.px, style).into()
    }
}

/// The pixel of scene point `p` in a frame of `size` pixels drawn with `bounds` (for tests
/// and for anything drawn on top of a frame).
pub fn pixel_of(bounds: Bounds, size: (u32, u32), p: [f64; 2]) -> (i32, i32) {
    View::new(bounds, size.0, size.1, 1.0).at(p)
}

type Result<T> = std::result::Result<T, String>;

fn fail<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Draws `frame` onto `area` (its whole size); `px` is the size of a nominal pixel.
pub fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    setting: &Setting,
    frame: &Frame,
    bounds: Bounds,
    px: f64,
) -> Result<()> {
    let (width, height) = area.dim_in_pixel();
    let v = View::new(bounds, width, height, px);
    background(area, &v, setting, width, height)?;
    if let Some(m) = setting.mouth {
        let pts: Vec<(i32, i32)> = (0..72)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 72.0;
                v.at([
                    m.center[0] + m.radii[0] * a.cos(),
                    m.center[1] + m.radii[1] * a.sin(),
                ])
            })
            .collect();
        area.draw(&Polygon::new(
            pts.clone(),
            colormap::MOUTH.mix(0.22).filled(),
        ))
        .map_err(fail)?;
        let mut ring = pts;
        ring.push(ring[0]);
        area.draw(&PathElement::new(
            ring,
            colormap::MOUTH.stroke_width(v.len(2.0)),
        ))
        .map_err(fail)?;
        let (x, y) = v.at([m.center[0], m.center[1] + m.radii[1]]);
        let label = v
            .font(13.0, true)
            .color(&colormap::MOUTH)
            .pos(Pos::new(HPos::Center, VPos::Bottom));
        area.draw(&Text::new("mouth", (x, y - v.len(4.0) as i32), label))
            .map_err(fail)?;
    }
    let (c, r) = setting.base;
    let (bx, by) = v.at(c);
    let base_r = (r * 1.15 * v.scale).round() as i32;
    area.draw(&Circle::new(
        (bx, by),
        base_r,
        colormap::MUTED.mix(0.35).filled(),
    ))
    .map_err(fail)?;
    arm(area, &v, frame)?;
    objects(area, &v, setting, frame)?;
    caption(area, &v, setting, frame, width)?;
    legend(area, &v, height)
}

fn background<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    v: &View,
    setting: &Setting,
    width: u32,
    height: u32,
) -> Result<()> {
    area.fill(&colormap::AIR).map_err(fail)?;
    let top = (CAPTION_PX as f64 * v.px) as i32;
    let surface_y = setting.surface.map(|s| v.at([0.0, s]).1);
    let water_top = surface_y.unwrap_or(top).clamp(top, height as i32);
    area.draw(&Rectangle::new(
        [(0, water_top), (width as i32, height as i32)],
        colormap::WATER.filled(),
    ))
    .map_err(fail)?;
    if let Some(y) = surface_y.filter(|&y| y > top && y < height as i32) {
        // A gentle ripple reads as "water" at a glance; its phase is fixed so the GIF does
        // not flicker.
        let amp = v.len(2.0) as f64;
        let pts: Vec<(i32, i32)> = (0..=width as i32 / 4)
            .map(|i| {
                let x = i * 4;
                (
                    x,
                    y + (amp * (x as f64 / (18.0 * v.px)).sin()).round() as i32,
                )
            })
            .collect();
        area.draw(&PathElement::new(
            pts,
            colormap::SURFACE.stroke_width(v.len(2.0)),
        ))
        .map_err(fail)?;
        let style = v
            .font(12.0, false)
            .color(&colormap::SURFACE)
            .pos(Pos::new(HPos::Right, VPos::Bottom));
        area.draw(&Text::new(
            "water surface",
            (width as i32 - v.len(8.0) as i32, y - v.len(5.0) as i32),
            style,
        ))
        .map_err(fail)?;
    }
    Ok(())
}

fn arm<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, v: &View, f: &Frame) -> Result<()> {
    let n = f.activation.len();
    for j in 0..n {
        let quad = vec![
            v.at(f.upper[j]),
            v.at(f.upper[j + 1]),
            v.at(f.lower[j + 1]),
            v.at(f.lower[j]),
        ];
        area.draw(&Polygon::new(quad, activation(f.activation[j][1]).filled()))
            .map_err(fail)?;
    }
    // Transverse muscles: the rungs between the pairs.
    for j in 0..=n {
        let rung = vec![v.at(f.upper[j]), v.at(f.lower[j])];
        area.draw(&PathElement::new(
            rung,
            colormap::OUTLINE.mix(0.55).stroke_width(v.len(1.0)),
        ))
        .map_err(fail)?;
    }
    // Longitudinal muscles: a dark casing under a band in their own activation colour, so a
    // pale (relaxed) muscle still shows against the water.
    for side in [&f.upper, &f.lower] {
        let path: Vec<(i32, i32)> = side.iter().map(|&p| v.at(p)).collect();
        area.draw(&PathElement::new(
            path,
            colormap::OUTLINE.stroke_width(v.len(7.0)),
        ))
        .map_err(fail)?;
    }
    for j in 0..n {
        for (side, k) in [(&f.upper, 0), (&f.lower, 2)] {
            let seg = vec![v.at(side[j]), v.at(side[j + 1])];
            area.draw(&PathElement::new(
                seg,
                activation(f.activation[j][k]).stroke_width(v.len(4.0)),
            ))
            .map_err(fail)?;
        }
    }
    // The tip closes the outline.
    let tip = vec![v.at(f.upper[n]), v.at(f.lower[n])];
    area.draw(&PathElement::new(
        tip,
        colormap::OUTLINE.stroke_width(v.len(3.0)),
    ))
    .map_err(fail)?;
    Ok(())
}

fn objects<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    v: &View,
    setting: &Setting,
    f: &Frame,
) -> Result<()> {
    let r = ((0.2 * v.scale).round() as i32).max(v.len(4.0) as i32);
    for (k, &p) in f.food.iter().enumerate() {
        let (x, y) = v.at(p);
        let eaten = f.eaten.get(k).copied().unwrap_or(false);
        let reward = setting.food_rewards.get(k).copied().unwrap_or(0.0);
        if eaten {
            area.draw(&Circle::new((x, y), r, colormap::FOOD.mix(0.35).filled()))
                .map_err(fail)?;
            area.draw(&Circle::new(
                (x, y),
                r,
                colormap::FOOD.stroke_width(v.len(1.5)),
            ))
            .map_err(fail)?;
        } else {
            area.draw(&Circle::new((x, y), r, colormap::FOOD.filled()))
                .map_err(fail)?;
            area.draw(&Circle::new(
                (x, y),
                r,
                colormap::OUTLINE.stroke_width(v.len(1.5)),
            ))
            .map_err(fail)?;
        }
        // Short labels under the piece: food pieces often lie close together.
        let (label, color) = if eaten {
            ("eaten".to_string(), &colormap::MUTED)
        } else {
            (format!("+{reward}"), &colormap::INK)
        };
        let style = v
            .font(12.0, false)
            .color(color)
            .pos(Pos::new(HPos::Center, VPos::Top));
        area.draw(&Text::new(label, (x, y + r + v.len(3.0) as i32), style))
            .map_err(fail)?;
    }
    for (k, &p) in f.targets.iter().enumerate() {
        let (x, y) = v.at(p);
        let hit = f.accomplished.get(k).copied().unwrap_or(false);
        if hit {
            area.draw(&Circle::new((x, y), r, colormap::TARGET.filled()))
                .map_err(fail)?;
        }
        for rr in [r, r / 2] {
            area.draw(&Circle::new(
                (x, y),
                rr,
                colormap::TARGET.stroke_width(v.len(2.0)),
            ))
            .map_err(fail)?;
        }
        let style = v
            .font(12.0, false)
            .color(&colormap::TARGET)
            .pos(Pos::new(HPos::Left, VPos::Center));
        area.draw(&Text::new(
            format!("target {}", k + 1),
            (x + r + v.len(4.0) as i32, y),
            style,
        ))
        .map_err(fail)?;
    }
    Ok(())
}

fn caption<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    v: &View,
    setting: &Setting,
    f: &Frame,
    width: u32,
) -> Result<()> {
    let h = (CAPTION_PX as f64 * v.px) as i32;
    area.draw(&Rectangle::new([(0, 0), (width as i32, h)], WHITE.filled()))
        .map_err(fail)?;
    area.draw(&PathElement::new(
        vec![(0, h), (width as i32, h)],
        colormap::MUTED.mix(0.4).stroke_width(v.len(1.0)),
    ))
    .map_err(fail)?;
    let pad = v.len(14.0) as i32;
    let t = f.step as f64 * setting.action_duration;
    let title = format!(
        "{}  ·  step {} / {}  ·  t = {t:.0}",
        setting.scene, f.step, setting.time_limit
    );
    let line1 = v.len(8.0) as i32;
    let line2 = v.len(32.0) as i32;
    let top_left = Pos::new(HPos::Left, VPos::Top);
    let top_right = Pos::new(HPos::Right, VPos::Top);
    area.draw(&Text::new(
        title,
        (pad, line1),
        v.font(18.0, true).color(&colormap::INK).pos(top_left),
    ))
    .map_err(fail)?;
    let ret = format!("return {}", signed(f.ret));
    area.draw(&Text::new(
        ret,
        (width as i32 - pad, line1),
        v.font(18.0, true).color(&colormap::INK).pos(top_right),
    ))
    .map_err(fail)?;
    let reward = if f.step == 0 {
        "episode start".to_string()
    } else {
        format!("reward {} this step", signed(f.reward))
    };
    area.draw(&Text::new(
        reward,
        (pad, line2),
        v.font(14.0, false).color(&colormap::MUTED).pos(top_left),
    ))
    .map_err(fail)?;
    let mut events: Vec<String> = f
        .eaten_now
        .iter()
        .map(|k| format!("ate food {}!", k + 1))
        .collect();
    events.extend(f.hit_now.iter().map(|k| format!("hit target {}!", k + 1)));
    if !events.is_empty() {
        area.draw(&Text::new(
            events.join("  "),
            (width as i32 - pad, line2),
            v.font(14.0, true).color(&colormap::FOOD).pos(top_right),
        ))
        .map_err(fail)?;
    }
    Ok(())
}

fn legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, v: &View, height: u32) -> Result<()> {
    let x0 = v.len(14.0) as i32;
    let bar_w = v.len(150.0) as i32;
    let bar_h = v.len(10.0) as i32;
    let y_bar = height as i32 - v.len(40.0) as i32;
    let small = |c: &'static RGBColor, pos| v.font(12.0, false).color(c).pos(pos);
    area.draw(&Text::new(
        "muscle activation",
        (x0, y_bar - v.len(4.0) as i32),
        small(&colormap::INK, Pos::new(HPos::Left, VPos::Bottom)),
    ))
    .map_err(fail)?;
    for i in 0..bar_w {
        let c = activation(i as f64 / (bar_w - 1) as f64);
        area.draw(&Rectangle::new(
            [(x0 + i, y_bar), (x0 + i + 1, y_bar + bar_h)],
            c.filled(),
        ))
        .map_err(fail)?;
    }
    area.draw(&Rectangle::new(
        [(x0, y_bar), (x0 + bar_w, y_bar + bar_h)],
        colormap::OUTLINE.stroke_width(v.len(1.0)),
    ))
    .map_err(fail)?;
    let below = y_bar + bar_h + v.len(3.0) as i32;
    area.draw(&Text::new(
        "0",
        (x0, below),
        small(&colormap::MUTED, Pos::new(HPos::Left, VPos::Top)),
    ))
    .map_err(fail)?;
    area.draw(&Text::new(
        "1",
        (x0 + bar_w, below),
        small(&colormap::MUTED, Pos::new(HPos::Right, VPos::Top)),
    ))
    .map_err(fail)?;
    area.draw(&Text::new(
        "fill: transverse   edges: dorsal (top), ventral (bottom)   food: reward",
        (x0 + bar_w + v.len(12.0) as i32, y_bar + bar_h / 2),
        small(&colormap::MUTED, Pos::new(HPos::Left, VPos::Center)),
    ))
    .map_err(fail)?;
    Ok(())
}

/// `+1.25` / `−0.01` with a true minus sign.
fn signed(x: f64) -> String {
    if x < 0.0 {
        format!("\u{2212}{:.2}", -x)
    } else {
        format!("+{x:.2}")
    }
}
