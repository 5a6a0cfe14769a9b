//! The run as an animated top view (`animation.gif`): the cable, the current goal,
//! the grippers and every obstacle's outline, with the MSE against the threshold,
//! one frame per snapshot (at most [`MAX_FRAMES`]).
//!
//! Frames are drawn with plotters' bitmap backend into an RGB buffer, mapped onto
//! one fixed palette (every colour drawn is in it, so no quantiser is needed) and
//! encoded by the `gif` crate, each frame as the rectangle that changed since the
//! previous one. Text uses the public-domain 8x8 font of `font8x8` (no system
//! fonts). Everything is drawn from the record after the run.

use std::path::Path;

use plotters::prelude::*;
use rayon::prelude::*;

use super::plot_err;
use crate::error::ScenarioError;
use crate::output::write_atomic;
use crate::record::{Moment, Snapshot};
use crate::view::SceneView;

/// At most this many frames: a longer run shows evenly spaced snapshots.
pub const MAX_FRAMES: usize = 300;

/// Frame width in pixels; the map below the header is as tall as the scene needs
/// at this width, between [`MIN_MAP`] pixels and the width.
const WIDTH: u32 = 480;
const MIN_MAP: u32 = 200;
/// The header band with the text and the MSE gauge.
const HEADER: u32 = 56;
/// Frames drawn and compressed in parallel at a time (bounds the memory held).
const CHUNK: usize = 32;
/// Delay of a frame, and of the last one, in hundredths of a second.
const DELAY: u16 = 6;
const LAST_DELAY: u16 = 300;

const PALETTE: [RGBColor; 10] = [
    RGBColor(255, 255, 255), // background
    RGBColor(0, 0, 0),       // text, grippers
    RGBColor(150, 150, 150), // obstacles
    RGBColor(225, 225, 225), // frame, gauge background
    RGBColor(31, 119, 180),  // goal
    RGBColor(214, 39, 40),   // cable
    RGBColor(44, 160, 44),   // MSE at or below the threshold
    RGBColor(255, 127, 14),  // MSE above the threshold
    RGBColor(90, 90, 90),    // scale bar, tracking points
    RGBColor(160, 200, 230), // the first goal during the initial motions
];
const WHITE_: RGBColor = PALETTE[0];
const BLACK_: RGBColor = PALETTE[1];
const OBSTACLE: RGBColor = PALETTE[2];
const LIGHT: RGBColor = PALETTE[3];
const GOAL: RGBColor = PALETTE[4];
const CABLE: RGBColor = PALETTE[5];
const BELOW: RGBColor = PALETTE[6];
const ABOVE: RGBColor = PALETTE[7];
const DARK: RGBColor = PALETTE[8];
const NEXT_GOAL: RGBColor = PALETTE[9];

/// What the animation shows besides the snapshots.
#[derive(Debug, Clone, Copy)]
pub struct AnimationInput<'a> {
    /// The title (the scenario's name).
    pub title: &'a str,
    /// The still scene.
    pub scene: &'a SceneView,
    /// The goals' tracking points.
    pub goals: &'a [Vec<[f64; 3]>],
    /// Each goal's MSE threshold.
    pub thresholds: &'a [f64],
    /// The snapshots, in order.
    pub snapshots: &'a [Snapshot],
}

/// The snapshots shown: all of them if there are at most `max`, else `max` evenly
/// spaced ones, the first and the last included.
pub fn frame_indices(snapshots: usize, max: usize) -> Vec<usize> {
    if snapshots <= max {
        return (0..snapshots).collect();
    }
    if max < 2 {
        return (0..max.min(snapshots)).collect();
    }
    (0..max)
        .map(|k| (k * (snapshots - 1) + (max - 1) / 2) / (max - 1))
        .collect()
}

/// Writes the animation to `path`; returns the number of frames.
///
/// # Errors
/// [`ScenarioError::Output`] if drawing, encoding or writing fails.
pub fn animation(path: &Path, input: &AnimationInput<'_>) -> Result<usize, ScenarioError> {
    let view = MapView::fit(input);
    let frames = frame_indices(input.snapshots.len(), MAX_FRAMES);
    let lut = Lut::new();
    let mut bytes = Vec::new();
    {
        let palette: Vec<u8> = PALETTE.iter().flat_map(|c| [c.0, c.1, c.2]).collect();
        let mut encoder = gif::Encoder::new(&mut bytes, WIDTH as u16, view.height as u16, &palette)
            .map_err(plot_err)?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(plot_err)?;
        let mut previous: Option<Vec<u8>> = None;
        for (c, chunk) in frames.chunks(CHUNK).enumerate() {
            // Drawn, then diffed and compressed, frame by frame in parallel; written in
            // order (the bytes do not depend on the thread count).
            let indexed: Vec<Vec<u8>> = chunk
                .par_iter()
                .map(|&i| {
                    let mut rgb = vec![0u8; (WIDTH * view.height * 3) as usize];
                    draw_frame(&mut rgb, input, &view, &input.snapshots[i])?;
                    Ok(lut.map(&rgb))
                })
                .collect::<Result<_, ScenarioError>>()?;
            let encoded: Vec<gif::Frame<'static>> = (0..chunk.len())
                .into_par_iter()
                .map(|j| {
                    let before = match j {
                        0 => previous.as_deref(),
                        _ => Some(indexed[j - 1].as_slice()),
                    };
                    let last = c * CHUNK + j + 1 == frames.len();
                    let delay = if last { LAST_DELAY } else { DELAY };
                    let mut frame = changed_part(&indexed[j], before, view.height, delay);
                    frame.make_lzw_pre_encoded();
                    frame
                })
                .collect();
            for frame in &encoded {
                encoder
                    .write_lzw_pre_encoded_frame(frame)
                    .map_err(plot_err)?;
            }
            previous = indexed.into_iter().last();
        }
    }
    write_atomic(path, &bytes)?;
    Ok(frames.len())
}

/// The part of `now` that differs from `before` (all of it for the first frame), as
/// a GIF frame drawn over the previous one.
fn changed_part(now: &[u8], before: Option<&[u8]>, height: u32, delay: u16) -> gif::Frame<'static> {
    let (w, h) = (WIDTH as usize, height as usize);
    let (mut x0, mut y0, mut x1, mut y1) = (0, 0, w, h);
    if let Some(before) = before {
        (x0, y0, x1, y1) = (w, h, 0, 0);
        for y in 0..h {
            let (a, b) = (&now[y * w..(y + 1) * w], &before[y * w..(y + 1) * w]);
            if a == b {
                continue;
            }
            let first = a.iter().zip(b).position(|(p, q)| p != q).unwrap_or(0);
            let last = a.iter().zip(b).rposition(|(p, q)| p != q).unwrap_or(0);
            (x0, x1) = (x0.min(first), x1.max(last + 1));
            (y0, y1) = (y0.min(y), y + 1);
        }
        if x1 <= x0 {
            (x0, y0, x1, y1) = (0, 0, 1, 1);
        }
    }
    let mut buffer = Vec::with_capacity((x1 - x0) * (y1 - y0));
    for y in y0..y1 {
        buffer.extend_from_slice(&now[y * w + x0..y * w + x1]);
    }
    gif::Frame {
        left: x0 as u16,
        top: y0 as u16,
        width: (x1 - x0) as u16,
        height: (y1 - y0) as u16,
        buffer: buffer.into(),
        delay,
        ..gif::Frame::default()
    }
}

/// RGB to palette index, 5 bits per channel, nearest colour.
struct Lut(Vec<u8>);

impl Lut {
    fn new() -> Self {
        let mut table = vec![0u8; 1 << 15];
        for (key, slot) in table.iter_mut().enumerate() {
            let c = [key >> 10 & 31, key >> 5 & 31, key & 31].map(|v| (v << 3 | 4) as i32);
            let dist = |p: &RGBColor| {
                let d = [p.0 as i32 - c[0], p.1 as i32 - c[1], p.2 as i32 - c[2]];
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            };
            *slot = (0..PALETTE.len())
                .min_by_key(|&i| dist(&PALETTE[i]))
                .unwrap_or(0) as u8;
        }
        // The palette's own colours map to themselves exactly.
        for (i, p) in PALETTE.iter().enumerate() {
            table[Self::key(p.0, p.1, p.2)] = i as u8;
        }
        Self(table)
    }

    fn key(r: u8, g: u8, b: u8) -> usize {
        ((r as usize >> 3) << 10) | ((g as usize >> 3) << 5) | (b as usize >> 3)
    }

    fn map(&self, rgb: &[u8]) -> Vec<u8> {
        let mut out = vec![0u8; rgb.len() / 3];
        for (o, p) in out.iter_mut().zip(rgb.chunks_exact(3)) {
            *o = self.0[Self::key(p[0], p[1], p[2])];
        }
        out
    }
}

/// The map's world-to-pixel transform (one scale for x and y, y up) and the frame's
/// height.
struct MapView {
    x0: f64,
    y1: f64,
    scale: f64,
    height: u32,
}

impl MapView {
    /// Frames everything the run shows: every snapshot's cable and grippers, the
    /// goals and the obstacles' outlines, with a margin of 5 %.
    fn fit(input: &AnimationInput<'_>) -> Self {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut add = |x: f64, y: f64| {
            if x.is_finite() && y.is_finite() {
                b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
            }
        };
        for s in input.snapshots {
            s.nodes.iter().for_each(|p| add(p[0], p[1]));
            for pose in &s.grippers {
                gripper_outline(pose, input.scene.cable_radius)
                    .into_iter()
                    .for_each(|(x, y)| add(x, y));
            }
        }
        input.goals.iter().flatten().for_each(|p| add(p[0], p[1]));
        for o in &input.scene.obstacles {
            o.outline().into_iter().for_each(|(x, y)| add(x, y));
        }
        if !b[0].is_finite() {
            b = [0.0, 0.0, 1.0, 1.0];
        }
        let margin = 0.05 * (b[2] - b[0]).max(b[3] - b[1]).max(1e-9);
        let (w, h) = (b[2] - b[0] + 2.0 * margin, b[3] - b[1] + 2.0 * margin);
        let scale = (WIDTH as f64 / w).min(WIDTH as f64 / h);
        let map = ((h * scale).ceil() as u32).clamp(MIN_MAP, WIDTH);
        let (cx, cy) = ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0);
        Self {
            x0: cx - WIDTH as f64 / scale / 2.0,
            y1: cy + map as f64 / scale / 2.0,
            scale,
            height: HEADER + map,
        }
    }

    fn px(&self, x: f64, y: f64) -> (i32, i32) {
        let clamp = |v: f64| v.clamp(-1e5, 1e5) as i32;
        (
            clamp((x - self.x0) * self.scale),
            HEADER as i32 + clamp((self.y1 - y) * self.scale),
        )
    }
}

fn draw_frame(
    rgb: &mut [u8],
    input: &AnimationInput<'_>,
    view: &MapView,
    snap: &Snapshot,
) -> Result<(), ScenarioError> {
    let scale;
    {
        let root = BitMapBackend::with_buffer(rgb, (WIDTH, view.height)).into_drawing_area();
        root.fill(&WHITE_).map_err(plot_err)?;
        for o in &input.scene.obstacles {
            let poly: Vec<(i32, i32)> = o.outline().iter().map(|&(x, y)| view.px(x, y)).collect();
            root.draw(&Polygon::new(poly, OBSTACLE.filled()))
                .map_err(plot_err)?;
        }
        // The cable at its true width, the goal over it.
        let cable: Vec<(i32, i32)> = snap.nodes.iter().map(|p| view.px(p[0], p[1])).collect();
        let width = (2.0 * input.scene.cable_radius * view.scale)
            .round()
            .clamp(2.0, 12.0);
        root.draw(&PathElement::new(cable, CABLE.stroke_width(width as u32)))
            .map_err(plot_err)?;
        if snap.tracking.len() < snap.nodes.len() {
            for p in &snap.tracking {
                root.draw(&Circle::new(view.px(p[0], p[1]), 2, DARK.filled()))
                    .map_err(plot_err)?;
            }
        }
        if let Some(g) = input.goals.get(snap.mse_goal()) {
            let color = if snap.goal.is_some() { GOAL } else { NEXT_GOAL };
            let line: Vec<(i32, i32)> = g.iter().map(|p| view.px(p[0], p[1])).collect();
            root.draw(&PathElement::new(line, color.stroke_width(2)))
                .map_err(plot_err)?;
        }
        for pose in &snap.grippers {
            draw_gripper(&root, view, pose, input.scene.cable_radius)?;
        }
        scale = draw_scale_bar(&root, view)?;
        draw_gauge(&root, input, snap)?;
        root.draw(&Rectangle::new(
            [
                (0, HEADER as i32),
                (WIDTH as i32 - 1, view.height as i32 - 1),
            ],
            LIGHT,
        ))
        .map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    let h = view.height as usize;
    draw_text(rgb, h, 6, 6, &header_line(input, snap));
    draw_text(rgb, h, 6, 22, &mse_line(input, snap));
    draw_text(rgb, h, 12, h - 26, &format!("{scale}"));
    let key = "red: cable, blue: goal";
    draw_text(rgb, h, WIDTH as usize - 8 - 8 * key.len(), h - 16, key);
    Ok(())
}

/// Half the length (along its x axis) and the half width of a gripper's box, in
/// cable radii.
const GRIPPER_BOX: (f64, f64) = (2.5, 1.5);

/// A gripper's box seen from above, its full orientation applied: the four corners,
/// then the tip of the tick along its x axis.
fn gripper_outline(pose: &[f64; 6], radius: f64) -> Vec<(f64, f64)> {
    let iso = crate::sim::isometry(pose);
    let (hx, hy) = (GRIPPER_BOX.0 * radius, GRIPPER_BOX.1 * radius);
    [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy), (2.0 * hx, 0.0)]
        .iter()
        .map(|&(x, y)| {
            let w = iso * nalgebra::Point3::new(x, y, 0.0);
            (w.x, w.y)
        })
        .collect()
}

/// A gripper: a box along its x axis (the cable leaves it along x), with its origin
/// marked and a tick along x.
fn draw_gripper<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    view: &MapView,
    pose: &[f64; 6],
    radius: f64,
) -> Result<(), ScenarioError> {
    let outline = gripper_outline(pose, radius);
    let corners: Vec<(i32, i32)> = outline[..4].iter().map(|&(x, y)| view.px(x, y)).collect();
    root.draw(&Polygon::new(corners, BLACK_.filled()))
        .map_err(plot_err)?;
    let tip = outline[4];
    root.draw(&PathElement::new(
        vec![view.px(pose[0], pose[1]), view.px(tip.0, tip.1)],
        BLACK_.stroke_width(2),
    ))
    .map_err(plot_err)?;
    root.draw(&Circle::new(view.px(pose[0], pose[1]), 2, WHITE_.filled()))
        .map_err(plot_err)?;
    Ok(())
}

/// A scale bar of a round length (1, 2 or 5 times a power of ten, at most about 100
/// pixels) in the map's lower left corner; returns the length.
fn draw_scale_bar<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    view: &MapView,
) -> Result<f64, ScenarioError> {
    let target = 100.0 / view.scale;
    let magnitude = 10f64.powf(target.log10().floor());
    let length = [5.0, 2.0, 1.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|l| *l <= target)
        .unwrap_or(magnitude);
    let px = (length * view.scale).round() as i32;
    let (x, y) = (12, view.height as i32 - 14);
    root.draw(&Rectangle::new([(x, y), (x + px, y + 3)], DARK.filled()))
        .map_err(plot_err)?;
    Ok(length)
}

/// The MSE against the threshold on a log scale (three decades either side): a bar,
/// green at or below the threshold, orange above, the threshold a black tick.
fn draw_gauge<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    input: &AnimationInput<'_>,
    snap: &Snapshot,
) -> Result<(), ScenarioError> {
    let (x0, x1, y0, y1) = (6, WIDTH as i32 - 6, 38, 50);
    root.draw(&Rectangle::new([(x0, y0), (x1, y1)], LIGHT.filled()))
        .map_err(plot_err)?;
    let (Some(mse), Some(&eps)) = (snap.mse, input.thresholds.get(snap.mse_goal())) else {
        return Ok(());
    };
    let at = |v: f64| {
        let t = ((v.max(1e-300) / eps).log10() / 6.0 + 0.5).clamp(0.0, 1.0);
        x0 + (t * (x1 - x0) as f64).round() as i32
    };
    let color = if mse <= eps { BELOW } else { ABOVE };
    root.draw(&Rectangle::new([(x0, y0), (at(mse), y1)], color.filled()))
        .map_err(plot_err)?;
    let tick = at(eps);
    root.draw(&Rectangle::new(
        [(tick - 1, y0 - 3), (tick + 1, y1 + 3)],
        BLACK_.filled(),
    ))
    .map_err(plot_err)?;
    Ok(())
}

fn header_line(input: &AnimationInput<'_>, snap: &Snapshot) -> String {
    let stage = match snap.goal {
        Some(g) => format!("Cfg {}/{}", g + 1, input.goals.len()),
        None => "initial motions".to_string(),
    };
    let moment = match snap.moment {
        Moment::Start => "start",
        Moment::Initial | Moment::Waypoint => "",
        Moment::Decision => "decision",
        Moment::GoalReached => "reached",
        Moment::End => "end",
    };
    format!("{}  sample {}  {stage}  {moment}", input.title, snap.sample)
}

fn mse_line(input: &AnimationInput<'_>, snap: &Snapshot) -> String {
    let eps = input.thresholds.get(snap.mse_goal()).copied();
    let fmt = |v: f64| {
        if (0.01..1e4).contains(&v) {
            format!("{v:.2}")
        } else {
            format!("{v:.2e}")
        }
    };
    match (snap.mse, eps) {
        (Some(m), Some(e)) => {
            // Close to the threshold, enough digits to tell them apart.
            let (mut a, mut b) = (fmt(m), fmt(e));
            if a == b && m != e {
                (a, b) = (format!("{m:.6e}"), format!("{e:.6e}"));
            }
            let cmp = if m <= e { "<=" } else { ">" };
            format!("MSE {a} {cmp} eps {b} (Cfg {})", snap.mse_goal() + 1)
        }
        _ => format!("true MSE {}", fmt(snap.true_mse)),
    }
}

/// Writes `text` into the RGB buffer (`height` rows of [`WIDTH`]) with the 8x8 font,
/// black; characters outside ASCII are skipped, text past the edge is cut.
fn draw_text(rgb: &mut [u8], height: usize, x: usize, y: usize, text: &str) {
    let w = WIDTH as usize;
    for (k, ch) in text.chars().filter(char::is_ascii).enumerate() {
        let glyph = font8x8::legacy::BASIC_LEGACY[ch as usize];
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                let (px, py) = (x + k * 8 + col, y + row);
                if bits >> col & 1 == 1 && px < w && py < height {
                    let i = (py * w + px) * 3;
                    rgb[i..i + 3].copy_from_slice(&[BLACK_.0, BLACK_.1, BLACK_.2]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_evenly_spaced_with_both_ends() {
        assert_eq!(frame_indices(5, 300), vec![0, 1, 2, 3, 4]);
        let f = frame_indices(1000, 300);
        assert_eq!(f.len(), 300);
        assert_eq!((f[0], f[299]), (0, 999));
        assert!(f.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn the_palette_maps_to_itself() {
        let lut = Lut::new();
        let rgb: Vec<u8> = PALETTE.iter().flat_map(|c| [c.0, c.1, c.2]).collect();
        assert_eq!(lut.map(&rgb), (0..PALETTE.len() as u8).collect::<Vec<_>>());
    }
}
