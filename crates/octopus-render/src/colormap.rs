//! The activation colour map and the fixed colours of a frame.

use plotters::style::RGBColor;

/// Matplotlib's *magma* from 1.0 down to 0.2 in nine even steps: lightness falls steadily
/// with activation, so a relaxed muscle is pale and a fully active one dark, and the order
/// reads the same in greyscale and for the colour-blind.
const MAGMA: [(u8, u8, u8); 9] = [
    (0xfc, 0xfd, 0xbf),
    (0xfe, 0xcf, 0x92),
    (0xfe, 0x9f, 0x6d),
    (0xf7, 0x70, 0x5c),
    (0xde, 0x49, 0x68),
    (0xb7, 0x37, 0x79),
    (0x8c, 0x29, 0x81),
    (0x64, 0x1a, 0x80),
    (0x3b, 0x0f, 0x70),
];

/// The colour of activation `a` (clamped to `[0, 1]`).
pub fn activation(a: f64) -> RGBColor {
    let t = if a.is_finite() {
        a.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (MAGMA.len() - 1) as f64;
    let i = (x.floor() as usize).min(MAGMA.len() - 2);
    let f = x - i as f64;
    let (a, b) = (MAGMA[i], MAGMA[i + 1]);
    let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Above the water surface.
pub const AIR: RGBColor = RGBColor(0xf7, 0xf9, 0xfc);
/// Below the water surface.
pub const WATER: RGBColor = RGBColor(0xd9, 0xea, 0xf5);
/// The surface line.
pub const SURFACE: RGBColor = RGBColor(0x3a, 0x7c, 0xa5);
/// Arm outline and transverse muscles.
pub const OUTLINE: RGBColor = RGBColor(0x3d, 0x23, 0x2c);
/// Food.
pub const FOOD: RGBColor = RGBColor(0x2f, 0x9e, 0x44);
/// The mouth region.
pub const MOUTH: RGBColor = RGBColor(0xe0, 0x9f, 0x1f);
/// Targets.
pub const TARGET: RGBColor = RGBColor(0xd6, 0x27, 0x28);
/// Text.
pub const INK: RGBColor = RGBColor(0x22, 0x22, 0x2b);
/// Secondary text and the base.
pub const MUTED: RGBColor = RGBColor(0x6b, 0x6f, 0x7a);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_map_runs_from_pale_to_dark_and_clamps() {
        let luma = |c: RGBColor| 0.2126 * c.0 as f64 + 0.7152 * c.1 as f64 + 0.0722 * c.2 as f64;
        let samples: Vec<f64> = (0..=20)
            .map(|i| luma(activation(i as f64 / 20.0)))
            .collect();
        assert!(samples.windows(2).all(|w| w[1] < w[0]), "{samples:?}");
        assert_eq!(activation(-1.0), activation(0.0));
        assert_eq!(activation(2.0), RGBColor(0x3b, 0x0f, 0x70));
        assert_eq!(activation(f64::NAN), activation(0.0));
    }
}
