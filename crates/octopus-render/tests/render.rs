//! Rendering a recorded episode: the GIF has one frame per step (subsampled when long), the
//! arm is where the simulation put it in the colour of its activation, and the plot decodes.

use std::path::PathBuf;

use octopus_record::{Header, Recorder};
use octopus_render::colormap;
use octopus_render::{render, RenderError, RenderOptions};
use octopus_sim::{Env, ResetOptions, Scene};

/// A 10-step `food` episode with every transverse muscle fully active (the arm's fill is
/// then the darkest colour of the map) and the dorsal ones half active.
fn recording() -> Vec<u8> {
    let mut env = Env::new(Scene::builtin("food").unwrap()).unwrap();
    let mut rec = Recorder::new(Vec::new(), &Header::new(&env, false)).unwrap();
    rec.reset_env(&mut env, Some(2), &ResetOptions::default())
        .unwrap();
    let action: Vec<f64> = (0..36)
        .map(|i| match i % 3 {
            0 => 0.5,
            1 => 1.0,
            _ => 0.0,
        })
        .collect();
    for _ in 0..10 {
        rec.step_env(&mut env, &action).unwrap();
    }
    rec.into_inner()
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("octopus-render-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn decode_gif(path: &std::path::Path) -> Vec<gif::Frame<'static>> {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let mut frames = Vec::new();
    while let Some(f) = dec.read_next_frame().unwrap() {
        frames.push(f.clone());
    }
    frames
}

#[test]
fn the_gif_has_every_frame_and_the_arm_in_its_activation_colour() {
    let dir = out_dir("gif");
    let opts = RenderOptions {
        width: 400,
        frames: true,
        ..RenderOptions::default()
    };
    let report = render(recording().as_slice(), &dir, &opts).unwrap();
    assert_eq!(report.frames, 11, "the reset and ten steps");
    assert_eq!(report.gif_frames, 11);
    let (w, h) = report.size;
    assert_eq!(w, 400);
    let frames = decode_gif(&dir.join("episode.gif"));
    assert_eq!(frames.len(), 11);
    assert!(frames
        .iter()
        .all(|f| (f.width as u32, f.height as u32) == (w, h)));
    for i in 0..11 {
        assert!(dir.join(format!("frame-{i:04}.png")).is_file(), "frame {i}");
    }

    // The middle of a compartment of the last frame, where the simulation put it, has the
    // colour of full transverse activation; a corner far from everything is water.
    let ep = octopus_render::episode::load(recording().as_slice(), 1).unwrap();
    let bounds = octopus_render::bounds(&ep);
    let last = ep.frames.last().unwrap();
    let j = 6;
    let quad = [
        last.upper[j],
        last.upper[j + 1],
        last.lower[j + 1],
        last.lower[j],
    ];
    let centre = [
        quad.iter().map(|p| p[0]).sum::<f64>() / 4.0,
        quad.iter().map(|p| p[1]).sum::<f64>() / 4.0,
    ];
    let (x, y) = octopus_render::frame::pixel_of(bounds, (w, h), centre);
    let f = frames.last().unwrap();
    let at = |x: i32, y: i32| {
        let i = 4 * (y as usize * w as usize + x as usize);
        [f.buffer[i], f.buffer[i + 1], f.buffer[i + 2]]
    };
    let near = |a: [u8; 3], c: plotters::style::RGBColor| {
        (a[0] as i32 - c.0 as i32).abs() <= 12
            && (a[1] as i32 - c.1 as i32).abs() <= 12
            && (a[2] as i32 - c.2 as i32).abs() <= 12
    };
    let arm = colormap::activation(1.0);
    assert!(near(at(x, y), arm), "arm pixel {:?} at {x},{y}", at(x, y));
    assert!(
        near(at(w as i32 - 3, h as i32 - 3), colormap::WATER),
        "{:?}",
        at(w as i32 - 3, h as i32 - 3)
    );
    // And the arm colour is not everywhere: it is a small part of the picture.
    let dark = (0..h as i32)
        .flat_map(|y| (0..w as i32).map(move |x| (x, y)))
        .filter(|&(x, y)| near(at(x, y), arm))
        .count();
    assert!(
        dark > 200 && dark < (w * h / 4) as usize,
        "{dark} arm pixels"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_still_and_the_plot_are_written_and_decode() {
    let dir = out_dir("plot");
    let opts = RenderOptions {
        width: 400,
        still: Some(3),
        ..RenderOptions::default()
    };
    render(recording().as_slice(), &dir, &opts).unwrap();
    let png = png::Decoder::new(std::fs::File::open(dir.join("reward.png")).unwrap());
    let reader = png.read_info().unwrap();
    assert_eq!(
        (reader.info().width, reader.info().height),
        octopus_render::plot::PLOT_SIZE
    );
    for svg in ["still.svg", "reward.svg"] {
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(text.starts_with("<svg") && text.contains("</svg>"), "{svg}");
    }
    let still = std::fs::read_to_string(dir.join("still.svg")).unwrap();
    assert!(
        still.contains("step 3 / 1000"),
        "the caption names the frame"
    );
    assert!(
        png::Decoder::new(std::fs::File::open(dir.join("still.png")).unwrap())
            .read_info()
            .is_ok()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn long_episodes_are_subsampled_and_bad_requests_refused() {
    let dir = out_dir("sub");
    let opts = RenderOptions {
        width: 300,
        max_gif_frames: 4,
        ..RenderOptions::default()
    };
    let report = render(recording().as_slice(), &dir, &opts).unwrap();
    assert_eq!(decode_gif(&dir.join("episode.gif")).len(), 4);
    assert_eq!(report.gif_frames, 4);

    let err = render(
        recording().as_slice(),
        &dir,
        &RenderOptions {
            episode: 2,
            ..RenderOptions::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            RenderError::NoEpisode {
                wanted: 2,
                found: 1
            }
        ),
        "{err}"
    );
    let err = render(
        recording().as_slice(),
        &dir,
        &RenderOptions {
            still: Some(11),
            ..RenderOptions::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("frames 0..=10"), "{err}");

    // A recording that does not replay is not drawn.
    let text = String::from_utf8(recording()).unwrap();
    let bad = text.replacen("\"reward\":-0.01", "\"reward\":-0.02", 1);
    let err = render(bad.as_bytes(), &dir, &RenderOptions::default()).unwrap_err();
    assert!(matches!(err, RenderError::Mismatch(_)), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
