//! Bitmaps: frames drawn at twice the size and averaged down (plotters' bitmap backend does
//! not antialias polygons), then written as PNG or as GIF animation frames.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use plotters::prelude::*;

use crate::episode::{Frame, Setting};
use crate::frame::{self, Bounds};
use crate::RenderError;

/// Supersampling factor.
const SS: u32 = 2;

/// An RGB image, 3 bytes per pixel, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The pixels.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The pixel at `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y * self.width + x) as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// Draws `frame` into a `width` × `height` image.
pub fn draw(
    setting: &Setting,
    frame: &Frame,
    bounds: Bounds,
    width: u32,
    height: u32,
) -> Result<Image, RenderError> {
    let (w, h) = (width * SS, height * SS);
    let mut big = vec![0u8; (w * h * 3) as usize];
    {
        let area = BitMapBackend::with_buffer(&mut big, (w, h)).into_drawing_area();
        frame::draw(&area, setting, frame, bounds, SS as f64).map_err(RenderError::Draw)?;
        area.present()
            .map_err(|e| RenderError::Draw(format!("{e:?}")))?;
    }
    Ok(downsample(&big, w, h))
}

fn downsample(big: &[u8], w: u32, h: u32) -> Image {
    let (width, height) = (w / SS, h / SS);
    let mut rgb = Vec::with_capacity((width * height * 3) as usize);
    let n = SS * SS;
    for y in 0..height {
        for x in 0..width {
            for c in 0..3 {
                let mut sum = 0u32;
                for dy in 0..SS {
                    for dx in 0..SS {
                        let i = 3 * ((y * SS + dy) * w + x * SS + dx) as usize + c;
                        sum += big[i] as u32;
                    }
                }
                rgb.push(((sum + n / 2) / n) as u8);
            }
        }
    }
    Image { width, height, rgb }
}

/// Writes `image` as a PNG.
pub fn write_png(image: &Image, path: &Path) -> Result<(), RenderError> {
    let io = |e: std::io::Error| RenderError::io(path, e);
    let file = BufWriter::new(File::create(path).map_err(io)?);
    let mut enc = png::Encoder::new(file, image.width, image.height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let encode = |e: png::EncodingError| RenderError::Encode(format!("{}: {e}", path.display()));
    let mut writer = enc.write_header().map_err(encode)?;
    writer.write_image_data(&image.rgb).map_err(encode)?;
    writer.finish().map_err(encode)
}

/// Writes `frames` as a looping GIF, `delay_cs` hundredths of a second per frame, the last
/// held for two seconds so the ending can be seen.
pub fn write_gif(frames: &[Image], delay_cs: u16, path: &Path) -> Result<(), RenderError> {
    let Some(first) = frames.first() else {
        return Err(RenderError::Encode("no frames to animate".into()));
    };
    let too_big = || RenderError::Encode("frames wider or taller than 65535 pixels".into());
    let w = u16::try_from(first.width).map_err(|_| too_big())?;
    let h = u16::try_from(first.height).map_err(|_| too_big())?;
    let io = |e: std::io::Error| RenderError::io(path, e);
    let file = BufWriter::new(File::create(path).map_err(io)?);
    let encode = |e: gif::EncodingError| RenderError::Encode(format!("{}: {e}", path.display()));
    let mut enc = gif::Encoder::new(file, w, h, &[]).map_err(encode)?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(encode)?;
    for (i, img) in frames.iter().enumerate() {
        // Speed 10 of 30 in NeuQuant: a palette good enough for the smooth colour map.
        let mut f = gif::Frame::from_rgb_speed(w, h, &img.rgb, 10);
        f.delay = if i + 1 == frames.len() { 200 } else { delay_cs };
        enc.write_frame(&f).map_err(encode)?;
    }
    Ok(())
}
