//! `comanip plot`: PNG figures of a recording in the manner of the paper's: force over time, the rendered mass
//! and damping over time, the belief per mode over time, and the spectrum of the tool velocity with its power
//! below and above 15 Hz (the polishing comparison). Time is the robot/sim clock of the message headers.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Once;

use comanip_protocol::msgs::{Belief, DriverStatus, RobotState};
use comanip_protocol::ros::WrenchStamped;
use comanip_protocol::{Message, decode, streams};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;

use crate::spectrum::{Psd, welch};
use crate::{Error, Log};

/// Where the paper splits the velocity spectrum of the polishing task, Hz.
pub const SPLIT_HZ: f64 = 15.0;
/// Most points drawn per line: longer series are decimated (every k-th sample).
const MAX_POINTS: usize = 4000;
const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const COLOURS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// What `comanip plot` wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlotReport {
    /// The PNG files written.
    pub files: Vec<PathBuf>,
    /// Figures not drawn, with why (no messages of their stream).
    pub skipped: Vec<String>,
    /// Mean square of the tool's linear velocity between 0.5 and 15 Hz, (m/s)^2 (0 without robot/state).
    pub velocity_power_below_15hz: f64,
    /// Mean square of the tool's linear velocity above 15 Hz, (m/s)^2.
    pub velocity_power_above_15hz: f64,
}

impl fmt::Display for PlotReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for p in &self.files {
            writeln!(f, "wrote {}", p.display())?;
        }
        for s in &self.skipped {
            writeln!(f, "skipped {s}")?;
        }
        writeln!(
            f,
            "velocity power: {:.3e} (m/s)^2 below {SPLIT_HZ} Hz, {:.3e} above",
            self.velocity_power_below_15hz, self.velocity_power_above_15hz
        )
    }
}

/// The series a recording holds, in seconds of the header clock since the first message.
#[derive(Debug, Default)]
struct Series {
    /// Which stream `force` came from.
    force_stream: &'static str,
    force: Vec<(f64, [f64; 3])>,
    raw_force: Vec<(f64, [f64; 3])>,
    mass: Vec<(f64, [f64; 3])>,
    damping: Vec<(f64, [f64; 3])>,
    force_reference: Vec<(f64, [f64; 3])>,
    modes: Vec<String>,
    belief: Vec<(f64, Vec<(usize, f64)>)>,
    velocity: Vec<(f64, [f64; 3])>,
}

fn stamp_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn is<M: Message>(topic: &str, stream: &streams::Stream<M>) -> bool {
    streams::find(topic).is_some_and(|i| i.name == stream.name)
}

fn read_series(log: &Log) -> Result<Series, Error> {
    let mut s = Series::default();
    log.for_each(|m| {
        let topic = m.channel.topic.as_str();
        let t = stamp_s(m.publish_time);
        if is(topic, &streams::SENSING_WRENCH) || is(topic, &streams::FT_RAW) {
            if let Ok(w) = decode::<WrenchStamped>(&m.data) {
                let f = w.wrench.force.to_array();
                if is(topic, &streams::SENSING_WRENCH) {
                    s.force.push((t, f));
                } else {
                    s.raw_force.push((t, f));
                }
            }
        } else if is(topic, &streams::DRIVER_STATUS) {
            if let Ok(d) = decode::<DriverStatus>(&m.data) {
                s.mass.push((t, [d.mass[0], d.mass[1], d.mass[2]]));
                s.damping.push((t, [d.damping[0], d.damping[1], d.damping[2]]));
                s.force_reference.push((t, d.force_reference.force.to_array()));
            }
        } else if is(topic, &streams::INTENT_BELIEF) {
            if let Ok(b) = decode::<Belief>(&m.data) {
                let mut row = Vec::with_capacity(b.modes.len());
                for (name, p) in b.modes.iter().zip(&b.probabilities) {
                    let i = match s.modes.iter().position(|m| m == name) {
                        Some(i) => i,
                        None => {
                            s.modes.push(name.clone());
                            s.modes.len() - 1
                        }
                    };
                    row.push((i, *p));
                }
                s.belief.push((t, row));
            }
        } else if is(topic, &streams::ROBOT_STATE)
            && let Ok(r) = decode::<RobotState>(&m.data)
        {
            s.velocity.push((t, r.twist.linear.to_array()));
        }
        Ok(())
    })?;
    s.force_stream = streams::SENSING_WRENCH.name;
    if s.force.is_empty() {
        s.force = std::mem::take(&mut s.raw_force);
        s.force_stream = streams::FT_RAW.name;
    }
    // One time origin for every figure: the first stamp of any plotted stream.
    let t0 = [
        s.force.first().map(|p| p.0),
        s.mass.first().map(|p| p.0),
        s.belief.first().map(|p| p.0),
        s.velocity.first().map(|p| p.0),
    ]
    .into_iter()
    .flatten()
    .fold(f64::INFINITY, f64::min);
    if t0.is_finite() {
        for v in [
            &mut s.force,
            &mut s.mass,
            &mut s.damping,
            &mut s.force_reference,
            &mut s.velocity,
        ] {
            v.iter_mut().for_each(|p| p.0 -= t0);
        }
        s.belief.iter_mut().for_each(|p| p.0 -= t0);
    }
    Ok(s)
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled font is valid; if registration failed, text would be missing but plots still drawn.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn plot_error(path: &Path, e: impl fmt::Display) -> Error {
    Error::Plot {
        path: path.to_owned(),
        reason: e.to_string(),
    }
}

fn decimate<T: Clone>(v: &[T]) -> Vec<T> {
    let step = v.len().div_ceil(MAX_POINTS).max(1);
    v.iter().step_by(step).cloned().collect()
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    // A constant series gets a visible band around it rather than a range of rounding noise.
    let pad = if hi - lo < 1e-9 {
        (lo.abs() * 0.1).max(1.0)
    } else {
        (hi - lo) * 0.05
    };
    (lo - pad, hi + pad)
}

/// One panel of x/y/z lines over time.
fn xyz_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    path: &Path,
    title: &str,
    y_desc: &str,
    series: &[(f64, [f64; 3])],
    names: [&str; 3],
) -> Result<(), Error> {
    let data = decimate(series);
    let t_end = data.last().map_or(1.0, |p| p.0.max(1e-3));
    let (lo, hi) = range(data.iter().flat_map(|p| p.1));
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_end, lo..hi)
        .map_err(|e| plot_error(path, e))?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_desc)
        .draw()
        .map_err(|e| plot_error(path, e))?;
    for (axis, name) in names.iter().enumerate() {
        let colour = COLOURS[axis];
        chart
            .draw_series(LineSeries::new(
                data.iter().map(|p| (p.0, p.1[axis])),
                colour.stroke_width(1),
            ))
            .map_err(|e| plot_error(path, e))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| plot_error(path, e))?;
    Ok(())
}

fn force_figure(s: &Series, path: &Path) -> Result<(), Error> {
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let title = format!("Force at the tool ({})", s.force_stream);
    xyz_panel(&root, path, &title, "force (N)", &s.force, ["Fx", "Fy", "Fz"])?;
    root.present().map_err(|e| plot_error(path, e))
}

fn impedance_figure(s: &Series, path: &Path) -> Result<(), Error> {
    let root = BitMapBackend::new(path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let panels = root.split_evenly((3, 1));
    xyz_panel(
        &panels[0],
        path,
        "Virtual mass (driver/status)",
        "mass (kg)",
        &s.mass,
        ["x", "y", "z"],
    )?;
    xyz_panel(
        &panels[1],
        path,
        "Virtual damping",
        "damping (N s/m)",
        &s.damping,
        ["x", "y", "z"],
    )?;
    xyz_panel(
        &panels[2],
        path,
        "Force reference",
        "force (N)",
        &s.force_reference,
        ["x", "y", "z"],
    )?;
    root.present().map_err(|e| plot_error(path, e))
}

fn belief_figure(s: &Series, path: &Path) -> Result<(), Error> {
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let data = decimate(&s.belief);
    let t_end = data.last().map_or(1.0, |p| p.0.max(1e-3));
    let mut chart = ChartBuilder::on(&root)
        .caption("Belief per mode (intent/belief)", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_end, -0.02..1.02)
        .map_err(|e| plot_error(path, e))?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("belief")
        .draw()
        .map_err(|e| plot_error(path, e))?;
    for (mode, name) in s.modes.iter().enumerate() {
        let colour = COLOURS[mode % COLOURS.len()];
        let points = data
            .iter()
            .filter_map(|(t, row)| row.iter().find(|(i, _)| *i == mode).map(|(_, p)| (*t, *p)));
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(|e| plot_error(path, e))?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| plot_error(path, e))?;
    root.present().map_err(|e| plot_error(path, e))
}

/// Welch spectra of vx, vy, vz, and the power below and above [`SPLIT_HZ`] of their sum.
fn velocity_spectra(s: &Series) -> Option<([Psd; 3], f64, f64)> {
    let v = &s.velocity;
    let span = v.last()?.0 - v.first()?.0;
    if v.len() < 2 || span <= 0.0 {
        return None;
    }
    let fs = (v.len() - 1) as f64 / span;
    let segment = 1024.min(prev_power_of_two(v.len()));
    let axis =
        |a: usize| -> Option<Psd> { welch(&v.iter().map(|p| p.1[a]).collect::<Vec<_>>(), fs, segment) };
    let psds = [axis(0)?, axis(1)?, axis(2)?];
    let below = psds.iter().map(|p| p.band_power(0.5, SPLIT_HZ)).sum();
    let above = psds.iter().map(|p| p.band_power(SPLIT_HZ, f64::INFINITY)).sum();
    Some((psds, below, above))
}

fn prev_power_of_two(n: usize) -> usize {
    if n == 0 {
        0
    } else {
        1 << (usize::BITS - 1 - n.leading_zeros())
    }
}

fn spectrum_figure(psds: &[Psd; 3], below: f64, above: f64, path: &Path) -> Result<(), Error> {
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let f_max = psds[0].freq_hz.last().copied().unwrap_or(1.0).min(200.0);
    let positive = psds
        .iter()
        .flat_map(|p| p.psd.iter().copied())
        .filter(|v| *v > 0.0 && v.is_finite());
    let (lo, hi) = positive.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo.max(hi * 1e-12), hi * 2.0)
    } else {
        (1e-12, 1.0)
    };
    let caption =
        format!("Tool velocity spectrum: power {below:.2e} (m/s)^2 below {SPLIT_HZ} Hz, {above:.2e} above");
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..f_max, (lo..hi).log_scale())
        .map_err(|e| plot_error(path, e))?;
    chart
        .configure_mesh()
        .x_desc("frequency (Hz)")
        .y_desc("PSD ((m/s)^2/Hz)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(|e| plot_error(path, e))?;
    for (axis, name) in ["vx", "vy", "vz"].iter().enumerate() {
        let colour = COLOURS[axis];
        let points = psds[axis]
            .freq_hz
            .iter()
            .zip(&psds[axis].psd)
            .filter(|(f, p)| **f <= f_max && **p > 0.0)
            .map(|(f, p)| (*f, p.max(lo)));
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(1)))
            .map_err(|e| plot_error(path, e))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .draw_series(LineSeries::new(
            [(SPLIT_HZ, lo), (SPLIT_HZ, hi)],
            BLACK.stroke_width(1),
        ))
        .map_err(|e| plot_error(path, e))?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| plot_error(path, e))?;
    root.present().map_err(|e| plot_error(path, e))
}

/// Draws every figure the recording has data for into `out_dir` (created if missing): `force.png`,
/// `impedance.png`, `belief.png`, `velocity_spectrum.png`.
pub fn plot(input: &Path, out_dir: &Path) -> Result<PlotReport, Error> {
    register_font();
    let log = Log::open(input)?;
    let s = read_series(&log)?;
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let mut report = PlotReport {
        files: Vec::new(),
        skipped: Vec::new(),
        velocity_power_below_15hz: 0.0,
        velocity_power_above_15hz: 0.0,
    };
    let mut figure = |name: &str, has_data: bool, why: &str, draw: &dyn Fn(&Path) -> Result<(), Error>| {
        let path = out_dir.join(name);
        if has_data {
            draw(&path)?;
            report.files.push(path);
        } else {
            report.skipped.push(format!("{name}: {why}"));
        }
        Ok::<(), Error>(())
    };
    figure(
        "force.png",
        !s.force.is_empty(),
        "no sensing/wrench or ft/raw",
        &|p| force_figure(&s, p),
    )?;
    figure("impedance.png", !s.mass.is_empty(), "no driver/status", &|p| {
        impedance_figure(&s, p)
    })?;
    figure(
        "belief.png",
        !s.belief.is_empty() && !s.modes.is_empty(),
        "no intent/belief",
        &|p| belief_figure(&s, p),
    )?;
    let spectra = velocity_spectra(&s);
    figure(
        "velocity_spectrum.png",
        spectra.is_some(),
        "no robot/state long enough for a spectrum",
        &|p| match &spectra {
            Some((psds, below, above)) => spectrum_figure(psds, *below, *above, p),
            None => Ok(()),
        },
    )?;
    if let Some((_, below, above)) = spectra {
        report.velocity_power_below_15hz = below;
        report.velocity_power_above_15hz = above;
    }
    Ok(report)
}
