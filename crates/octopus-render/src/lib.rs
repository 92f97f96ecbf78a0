//! # octopus-render
//!
//! Headless pictures of a recorded octopus arm episode: an animated GIF, an SVG still, PNG
//! frames, and a plot of reward and return over time. The recording is re-simulated (and
//! verified bit for bit on the way) because drawing needs the whole arm and its muscle
//! activations, which the state has.
//!
//! Each compartment is filled with the colour of its transverse activation and edged by its
//! dorsal (top) and ventral (bottom) longitudinal activations, on one perceptually ordered
//! map (pale = relaxed, dark = fully active); food, the mouth, targets and the water surface
//! are drawn in fixed colours, with a caption (step, time, reward, return) and a legend.
//! Text uses a subset of DejaVu Sans embedded in the crate, so no system font is needed.
//!
//! # Layout
//! - [`episode`]: replaying a recording into [`Frame`]s.
//! - [`frame`]: drawing one frame on any plotters backend.
//! - [`colormap`]: the activation map and the palette.
//! - [`raster`]: antialiased bitmaps, PNG and GIF output.
//! - [`plot`]: the reward and return plot.
//!
//! # Example
//! ```no_run
//! let report = octopus_render::render_file(
//!     "episode.jsonl".as_ref(),
//!     "out".as_ref(),
//!     &octopus_render::RenderOptions::default(),
//! )?;
//! println!("{} frames", report.frames);
//! # Ok::<(), octopus_render::RenderError>(())
//! ```
#![deny(missing_docs)]

pub mod colormap;
pub mod episode;
pub mod frame;
pub mod plot;
pub mod raster;

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::sync::Once;

use octopus_record::{Mismatch, RecordError};
use plotters::prelude::*;
use thiserror::Error;

pub use episode::{Episode, Frame, Setting};
pub use frame::Bounds;
pub use raster::Image;

/// Why a recording could not be rendered.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RenderError {
    /// The recording could not be read or replayed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The recording does not replay bit for bit, so its pictures would be wrong.
    #[error("the recording does not replay bit for bit: {0}")]
    Mismatch(Mismatch),
    /// The requested episode is not in the recording.
    #[error("episode {wanted} was asked for, the recording has {found}")]
    NoEpisode {
        /// Requested (from 1).
        wanted: u64,
        /// Present.
        found: u64,
    },
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Drawing failed.
    #[error("drawing failed: {0}")]
    Draw(String),
    /// Encoding an image failed.
    #[error("encoding failed: {0}")]
    Encode(String),
    /// An option is out of range.
    #[error("invalid option: {0}")]
    Option(String),
}

impl RenderError {
    fn io(path: &Path, source: std::io::Error) -> RenderError {
        RenderError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// What to render.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RenderOptions {
    /// Episode of the recording, from 1 (default: 1).
    pub episode: u64,
    /// Also write every frame as `frame-NNNN.png` (default: no).
    pub frames: bool,
    /// Frame for `still.svg` and `still.png` (default: the last).
    pub still: Option<usize>,
    /// Most frames in `episode.gif`; longer episodes are subsampled evenly (default: 120).
    pub max_gif_frames: usize,
    /// Frame width in pixels; the height follows the scene (default: 800).
    pub width: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            episode: 1,
            frames: false,
            still: None,
            max_gif_frames: 120,
            width: 800,
        }
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Frames in the episode (the reset and one per step).
    pub frames: usize,
    /// Frames in the GIF.
    pub gif_frames: usize,
    /// Frame size in pixels.
    pub size: (u32, u32),
    /// Files written, in order.
    pub files: Vec<PathBuf>,
}

/// Renders the recording at `path` into the directory `out` (created if missing).
pub fn render_file(
    path: &Path,
    out: &Path,
    options: &RenderOptions,
) -> Result<Report, RenderError> {
    render_file_with(path, out, options, &mut |_| {})
}

/// [`render_file`], telling `progress` how far it got.
pub fn render_file_with(
    path: &Path,
    out: &Path,
    options: &RenderOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Report, RenderError> {
    let file = File::open(path).map_err(|e| RenderError::Record(RecordError::Io(e)))?;
    render_with(BufReader::new(file), out, options, progress)
}

/// How far a render got, for a progress display.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// The recording has been replayed (verified) and `to_draw` frames will be drawn.
    Replayed {
        /// Frames to draw (the GIF's, plus every frame with [`RenderOptions::frames`]).
        to_draw: usize,
    },
    /// One more frame has been drawn (`drawn` of `to_draw` so far).
    Drew {
        /// Frames drawn so far.
        drawn: usize,
    },
}

/// Renders a recording read from `input` into the directory `out`: `episode.gif`,
/// `still.svg`, `still.png`, `reward.png`, `reward.svg`, and with `frames` the PNG frames.
pub fn render<R: BufRead>(
    input: R,
    out: &Path,
    options: &RenderOptions,
) -> Result<Report, RenderError> {
    render_with(input, out, options, &mut |_| {})
}

/// [`render`], telling `progress` how far it got: drawing the frames takes most of the time
/// (a second or more per hundred frames at the default width).
pub fn render_with<R: BufRead>(
    input: R,
    out: &Path,
    options: &RenderOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Report, RenderError> {
    if options.max_gif_frames < 2 || !(200..=4000).contains(&options.width) {
        return Err(RenderError::Option(
            "max_gif_frames must be at least 2 and width within 200..=4000".into(),
        ));
    }
    register_fonts();
    let ep = episode::load(input, options.episode)?;
    std::fs::create_dir_all(out).map_err(|e| RenderError::io(out, e))?;
    let bounds = bounds(&ep);
    let size = frame_size(bounds, options.width);
    let mut files = Vec::new();

    let last = ep.frames.len() - 1;
    let still = options.still.unwrap_or(last);
    if still > last {
        return Err(RenderError::Option(format!(
            "still frame {still} was asked for, the episode has frames 0..={last}"
        )));
    }
    let svg = out.join("still.svg");
    {
        let area = SVGBackend::new(&svg, size).into_drawing_area();
        frame::draw(&area, &ep.setting, &ep.frames[still], bounds, 1.0)
            .map_err(RenderError::Draw)?;
        area.present()
            .map_err(|e| RenderError::Draw(format!("{e:?}")))?;
    }
    files.push(svg);
    let png = out.join("still.png");
    raster::write_png(
        &raster::draw(&ep.setting, &ep.frames[still], bounds, size.0, size.1)?,
        &png,
    )?;
    files.push(png);

    let picks = subsample(ep.frames.len(), options.max_gif_frames);
    let to_draw = if options.frames {
        ep.frames.len()
    } else {
        picks.len()
    };
    progress(Progress::Replayed { to_draw });
    let mut images = Vec::with_capacity(picks.len());
    let mut drawn = 0;
    for (i, f) in ep.frames.iter().enumerate() {
        let wanted = picks.binary_search(&i).is_ok();
        if !wanted && !options.frames {
            continue;
        }
        let image = raster::draw(&ep.setting, f, bounds, size.0, size.1)?;
        drawn += 1;
        progress(Progress::Drew { drawn });
        if options.frames {
            let p = out.join(format!("frame-{i:04}.png"));
            raster::write_png(&image, &p)?;
            files.push(p);
        }
        if wanted {
            images.push(image);
        }
    }
    let gif = out.join("episode.gif");
    raster::write_gif(&images, 8, &gif)?;
    files.push(gif);
    for name in ["reward.png", "reward.svg"] {
        let p = out.join(name);
        plot::write(&ep, &p)?;
        files.push(p);
    }
    Ok(Report {
        frames: ep.frames.len(),
        gif_frames: images.len(),
        size,
        files,
    })
}

/// Indices of at most `max` frames out of `n`, evenly spread, always the first and the last.
pub fn subsample(n: usize, max: usize) -> Vec<usize> {
    if n <= max {
        return (0..n).collect();
    }
    let mut v: Vec<usize> = (0..max)
        .map(|k| ((k as f64) * (n - 1) as f64 / (max - 1) as f64).round() as usize)
        .collect();
    v.dedup();
    v
}

/// Everything the episode ever shows (arm, food, targets, mouth, base), with a margin.
pub fn bounds(ep: &Episode) -> Bounds {
    let mut b = Bounds {
        x0: f64::INFINITY,
        x1: f64::NEG_INFINITY,
        y0: f64::INFINITY,
        y1: f64::NEG_INFINITY,
    };
    fn add(b: &mut Bounds, p: [f64; 2]) {
        b.x0 = b.x0.min(p[0]);
        b.x1 = b.x1.max(p[0]);
        b.y0 = b.y0.min(p[1]);
        b.y1 = b.y1.max(p[1]);
    }
    for f in &ep.frames {
        let points = f
            .upper
            .iter()
            .chain(&f.lower)
            .chain(&f.food)
            .chain(&f.targets);
        points.for_each(|&p| add(&mut b, p));
    }
    if let Some(m) = ep.setting.mouth {
        add(&mut b, [m.center[0] - m.radii[0], m.center[1] - m.radii[1]]);
        add(&mut b, [m.center[0] + m.radii[0], m.center[1] + m.radii[1]]);
    }
    let (c, r) = ep.setting.base;
    add(&mut b, [c[0] - r, c[1] - r]);
    add(&mut b, [c[0] + r, c[1] + r]);
    // Show the surface when it is near what happens; a surface far away would only squash
    // the arm.
    if let Some(s) = ep.setting.surface {
        let span = (b.y1 - b.y0).max(1.0);
        if s > b.y0 - 0.5 * span && s < b.y1 + 0.5 * span {
            let x = b.x0;
            add(&mut b, [x, s + 0.6]);
            add(&mut b, [x, s - 0.2]);
        }
    }
    let pad = 0.06 * (b.x1 - b.x0).max(b.y1 - b.y0) + 0.4;
    // Room at the bottom for the legend.
    Bounds {
        x0: b.x0 - pad,
        x1: b.x1 + pad,
        y0: b.y0 - pad - 0.08 * (b.x1 - b.x0),
        y1: b.y1 + pad,
    }
}

/// Frame size for `bounds` at `width` pixels: the world keeps its aspect ratio, within
/// 0.45 to 1.25 of the width (a straight arm would otherwise give a thin strip).
pub fn frame_size(bounds: Bounds, width: u32) -> (u32, u32) {
    let aspect = ((bounds.y1 - bounds.y0) / (bounds.x1 - bounds.x0)).clamp(0.45, 1.25);
    let world_h = (width as f64 * aspect).round() as u32;
    // Even sizes keep the 2× supersampling exact.
    let h = world_h + frame::CAPTION_PX;
    (width & !1, h & !1)
}

/// Registers the embedded fonts as plotters' `sans-serif`, once per process. Rendering calls
/// it; other plotters users in the same program (the benchmarks' charts) call it before
/// drawing text, which plotters with `ab_glyph` cannot measure without a registered font.
pub fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let regular = include_bytes!("../assets/DejaVuSans-subset.ttf");
        let bold = include_bytes!("../assets/DejaVuSans-Bold-subset.ttf");
        // NOTE: the bytes are compiled in and known to be valid fonts, so this cannot fail
        // at run time; a test checks it.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, regular);
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, bold);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_fonts_are_valid() {
        let regular = include_bytes!("../assets/DejaVuSans-subset.ttf");
        assert!(plotters::style::register_font("test-regular", FontStyle::Normal, regular).is_ok());
        let bold = include_bytes!("../assets/DejaVuSans-Bold-subset.ttf");
        assert!(plotters::style::register_font("test-bold", FontStyle::Bold, bold).is_ok());
    }

    #[test]
    fn subsampling_keeps_the_ends_and_the_limit() {
        assert_eq!(subsample(5, 10), vec![0, 1, 2, 3, 4]);
        let v = subsample(1001, 120);
        assert_eq!(v.len(), 120);
        assert_eq!((v[0], v[119]), (0, 1000));
        assert!(v.windows(2).all(|w| w[0] < w[1]));
    }
}
