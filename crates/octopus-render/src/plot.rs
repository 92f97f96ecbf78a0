//! The reward and return of an episode over time, as PNG and SVG.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::colormap;
use crate::episode::Episode;
use crate::RenderError;

/// Size of the plot in pixels.
pub const PLOT_SIZE: (u32, u32) = (800, 460);

/// Writes the plot as PNG (`.png`) or SVG (any other extension).
pub fn write(episode: &Episode, path: &Path) -> Result<(), RenderError> {
    if path.extension().is_some_and(|e| e == "png") {
        let (w, h) = PLOT_SIZE;
        let mut buf = vec![0u8; (w * h * 3) as usize];
        {
            let area = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            plot(&area, episode).map_err(|e| RenderError::Draw(e.to_string()))?;
            area.present()
                .map_err(|e| RenderError::Draw(format!("{e:?}")))?;
        }
        let image = crate::raster::Image {
            width: w,
            height: h,
            rgb: buf,
        };
        crate::raster::write_png(&image, path)
    } else {
        let area = SVGBackend::new(path, PLOT_SIZE).into_drawing_area();
        plot(&area, episode).map_err(|e| RenderError::Draw(e.to_string()))?;
        area.present()
            .map_err(|e| RenderError::Draw(format!("{e:?}")))
    }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Two panels sharing the time axis: the return (what the agent maximises) on top, the
/// reward of each step below, where eating shows as spikes.
fn plot<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, ep: &Episode) -> DrawResult<DB> {
    area.fill(&WHITE)?;
    let area = area.titled(
        &format!("{}: reward and return over the episode", ep.setting.scene),
        ("sans-serif", 20)
            .into_font()
            .style(FontStyle::Bold)
            .color(&colormap::INK),
    )?;
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 * 58 / 100);
    let steps: Vec<(f64, f64, f64)> = ep
        .frames
        .iter()
        .map(|f| (f.step as f64, f.reward, f.ret))
        .collect();
    let last = steps.last().map_or(1.0, |s| s.0.max(1.0));
    let range = |vals: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = vals.fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        let pad = ((hi - lo) * 0.08).max(0.05);
        (lo - pad)..(hi + pad)
    };
    let label = ("sans-serif", 14).into_font().color(&colormap::INK);

    let mut chart = ChartBuilder::on(&top)
        .margin(12)
        .x_label_area_size(28)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..last, range(&mut steps.iter().map(|s| s.2)))?;
    chart
        .configure_mesh()
        .y_desc("return")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .max_light_lines(2)
        .label_style(label.clone())
        .axis_desc_style(label.clone())
        .light_line_style(colormap::MUTED.mix(0.1))
        .draw()?;
    chart.draw_series(LineSeries::new(
        steps.iter().map(|s| (s.0, s.2)),
        colormap::SURFACE.stroke_width(3),
    ))?;
    for f in ep
        .frames
        .iter()
        .filter(|f| !f.eaten_now.is_empty() || !f.hit_now.is_empty())
    {
        let what: Vec<String> = f
            .eaten_now
            .iter()
            .map(|k| format!("food {}", k + 1))
            .chain(f.hit_now.iter().map(|k| format!("target {}", k + 1)))
            .collect();
        let p = (f.step as f64, f.ret);
        chart.draw_series(std::iter::once(Circle::new(p, 5, colormap::FOOD.filled())))?;
        // Labels sit left of their point: events happen late in an episode, near the
        // right edge.
        let style = ("sans-serif", 13)
            .into_font()
            .color(&colormap::FOOD)
            .pos(Pos::new(HPos::Right, VPos::Center));
        chart.draw_series(std::iter::once(
            EmptyElement::at(p) + Text::new(format!("ate {}", what.join(", ")), (-10, 0), style),
        ))?;
    }

    let mut chart = ChartBuilder::on(&bottom)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..last, range(&mut steps.iter().map(|s| s.1)))?;
    chart
        .configure_mesh()
        .x_desc("step (action)")
        .y_desc("reward")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .max_light_lines(2)
        .label_style(label.clone())
        .axis_desc_style(label)
        .light_line_style(colormap::MUTED.mix(0.1))
        .draw()?;
    chart.draw_series(steps.iter().skip(1).map(|s| {
        PathElement::new(
            vec![(s.0, 0.0), (s.0, s.1)],
            colormap::TARGET.stroke_width(2),
        )
    }))?;
    Ok(())
}
