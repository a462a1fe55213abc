//! Figures of a run, as a control engineer reads them after a flight of the quadrotor with its
//! slung payload (paper Figs. 8/9, 11 and 14), drawn with `plotters` and no system dependency:
//! the text is set in an embedded DejaVu Sans, so it works headless with no fonts installed.
//!
//! The output format follows the file's extension: `.png` (bitmap) or `.svg`; any other
//! extension is an error. Every figure is drawn from [`Row`]s; non-finite samples are left out
//! (the line breaks there), each line is decimated to about 2000 points (keeping each bucket's
//! minimum and maximum, so overshoot peaks survive), and axis ranges come from the data with a
//! small margin (a constant signal gets a band around its value, no data a default range).
//!
//! A figure with no data at all (no series, or only series without rows) is still written: a
//! valid plot with default axes whose title ends in "(no data)". Nothing here panics; every
//! failure is a [`PlotError`].

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::backend::{BitMapBackend, DrawingBackend, SVGBackend};
use plotters::chart::ChartBuilder;
use plotters::coord::CoordTranslate;
use plotters::coord::Shift;
use plotters::drawing::{DrawingArea, DrawingAreaErrorKind, IntoDrawingArea};
use plotters::element::{Circle, DashedPathElement, DottedPathElement, PathElement, Text};
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{Color, FontStyle, IntoFont, RGBColor, ShapeStyle, TextStyle, WHITE};

/// A pixel position on a drawing area.
use crate::log::Row;

/// One run to draw: a label (controller name like "pid", "pid-sogp", "ibs", "ibs-sogp", "ibks",
/// "ibks-sogp") and its rows.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend label; the paper's controller names get the paper's colours and dashes.
    pub label: &'a str,
    /// The run's rows, one per control step.
    pub rows: &'a [Row],
}

/// Why a figure could not be written.
#[derive(Debug)]
pub enum PlotError {
    /// The file's extension names no format this module writes (only `.png` and `.svg`).
    UnsupportedFormat {
        /// The requested output file.
        path: PathBuf,
    },
    /// The embedded font could not be loaded.
    Font {
        /// The figure that needed it.
        path: PathBuf,
    },
    /// The output directory could not be created.
    Io {
        /// The directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Drawing or encoding/writing the figure failed.
    Draw {
        /// The output file.
        path: PathBuf,
        /// What plotters reported.
        message: String,
    },
}

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlotError::UnsupportedFormat { path } => {
                write!(f, "cannot plot to {}: unsupported file extension (use .png or .svg)", path.display())
            }
            PlotError::Font { path } => {
                write!(f, "cannot plot to {}: the embedded font failed to load", path.display())
            }
            PlotError::Io { path, source } => {
                write!(f, "cannot create plot directory {}: {source}", path.display())
            }
            PlotError::Draw { path, message } => {
                let message = message.replace('\n', " ");
                write!(f, "cannot draw plot {}: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for PlotError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            PlotError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Paper Fig. 8/9: three stacked panels — North x \[m\], East y \[m\], altitude h = −z \[m\] —
/// against time. The reference is the shaped setpoint the controller tracks (`setpoint_ned_m`,
/// the CSV's `sp_*`: black dashed), the raw scenario command (`cmd_ned_m`) a thin grey guide
/// under it, and one thick line per series. Both references are those of the first series with
/// rows.
pub fn position_vs_command(path: &Path, title: &str, runs: &[Series]) -> Result<(), PlotError> {
    render(path, &position_figure(title, runs))
}

/// Paper Fig. 14, read at a glance: five stacked panels against time — α \[deg\] (the cable's
/// angle from the vertical), the swing's North and East angle components \[deg\] (the cable's
/// angle from the vertical in the North–down and East–down planes: `atan2(sin α cos β, cos α)`
/// and `atan2(sin α sin β, cos α)`, each within ±α, continuous through the vertical), the
/// azimuth β \[deg\] only where α > [`BETA_MIN_ALPHA_DEG`] (else a gap: below it β is not
/// defined by the data), and the payload mass \[kg\]; one line per series.
pub fn swing_and_mass(path: &Path, title: &str, runs: &[Series]) -> Result<(), PlotError> {
    render(path, &swing_figure(title, runs))
}

/// Paper Fig. 11: East y (horizontal axis) vs North x (vertical) path, the shaped setpoint's
/// path dashed and the raw command's thin grey (those of the first series with rows), one line
/// per series, equal aspect (1 m is as long on both axes).
pub fn xy_path(path: &Path, title: &str, runs: &[Series]) -> Result<(), PlotError> {
    render(path, &xy_figure(title, runs))
}

/// Below this α \[deg\] the swing figure leaves β out: the azimuth of a cable this close to the
/// vertical is noise (and the plant holds it below its own threshold).
pub const BETA_MIN_ALPHA_DEG: f64 = 2.0;

/// The limits a single run's figures draw as lines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunLimits {
    /// The per-axis tilt limit `MPC_TILTMAX_AIR` \[deg\]: ±this on the roll and pitch panels.
    pub tilt_max_deg: f64,
    /// The rotor speed limit \[rad/s\]: the motor panels show ω/ω_max against the command.
    pub omega_max_rad_s: f64,
}

impl Default for RunLimits {
    /// The parameter table's `MPC_TILTMAX_AIR` and the default plant's ω_max.
    fn default() -> Self {
        RunLimits {
            tilt_max_deg: f64::from(plumb_firmware::params::ParamId::MPC_TILTMAX_AIR.info().default),
            omega_max_rad_s: crate::plant::PlantParams::default().omega_max_rad_s,
        }
    }
}

/// For a single run (`run --out DIR`): writes `<stem>-position.<ext>` (as
/// [`position_vs_command`], one series), `<stem>-attitude.<ext>` (roll and pitch with their
/// commands and the ±tilt-limit lines, yaw), `<stem>-motors.<ext>` (one panel per motor: the
/// command and the rotor speed, both as fractions of ω_max, on one shared scale) and
/// `<stem>-swing.<ext>` (as [`swing_and_mass`]) into `dir`, creating `dir` if needed; returns
/// the paths written. `stem` names the run (`<scenario>-<controller>`, so a second run into the
/// same directory does not replace the first's figures), `ext` is `png` or `svg`.
pub fn single_run(
    dir: &Path,
    stem: &str,
    ext: &str,
    title: &str,
    label: &str,
    rows: &[Row],
    limits: &RunLimits,
) -> Result<Vec<PathBuf>, PlotError> {
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Io { path: dir.to_path_buf(), source })?;
    let figures = single_run_figures(title, label, rows, limits);
    let mut written = Vec::with_capacity(figures.len());
    for (name, fig) in &figures {
        let path = dir.join(format!("{stem}-{name}.{ext}"));
        render(&path, fig)?;
        written.push(path);
    }
    Ok(written)
}

fn single_run_figures(
    title: &str,
    label: &str,
    rows: &[Row],
    limits: &RunLimits,
) -> [(&'static str, Figure); 4] {
    let runs = [Series { label, rows }];
    [
        ("position", position_figure(title, &runs)),
        ("attitude", attitude_figure(title, label, rows, limits.tilt_max_deg)),
        ("motors", motors_figure(title, rows, limits.omega_max_rad_s)),
        ("swing", swing_figure(title, &runs)),
    ]
}

/// One line as a figure draws it: for tests and tools that check what a plot shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// The figure (`position`, `attitude`, `motors`, `swing`, `xy`).
    pub figure: String,
    /// The panel's axis label.
    pub panel: String,
    /// The line's legend label (e.g. `setpoint (shaped)`, `raw command`, the controller).
    pub label: String,
    /// The points drawn, in data units (after decimation, which keeps each bucket's extremes;
    /// a gap between segments is not marked).
    pub points: Vec<(f64, f64)>,
    /// The panel's y range as drawn.
    pub y_range: Range<f64>,
}

fn traces(name: &str, fig: &Figure) -> Vec<Trace> {
    fig.panels
        .iter()
        .flat_map(|p| {
            let y_range = panel_y_range(p);
            p.lines.iter().map(move |l| Trace {
                figure: name.to_string(),
                panel: p.y_label.clone(),
                label: l.label.clone(),
                points: l.segments.iter().flatten().copied().collect(),
                y_range: y_range.clone(),
            })
        })
        .collect()
}

/// Every line the figures of [`single_run`] draw.
pub fn single_run_traces(label: &str, rows: &[Row], limits: &RunLimits) -> Vec<Trace> {
    single_run_figures("", label, rows, limits).iter().flat_map(|(n, f)| traces(n, f)).collect()
}

/// Every line the comparison figures ([`position_vs_command`], [`swing_and_mass`], [`xy_path`])
/// draw.
pub fn compare_traces(runs: &[Series]) -> Vec<Trace> {
    let mut out = traces("position", &position_figure("", runs));
    out.extend(traces("swing", &swing_figure("", runs)));
    out.extend(traces("xy", &xy_figure("", runs)));
    out
}

// ---------------------------------------------------------------------------------------------
// Styles

/// How a line is broken up, drawn with plotters' own elements (`PathElement`,
/// `DashedPathElement`, `DottedPathElement`); lengths in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pattern {
    Solid,
    /// Dash and gap.
    Dashed(u32, u32),
    /// A dot every so many pixels.
    Dotted(u32),
}

const SOLID: Pattern = Pattern::Solid;
const DASHED: Pattern = Pattern::Dashed(10, 6);
const DOTTED: Pattern = Pattern::Dotted(6);
/// The command line: long dashes, short gaps (plotters has no dash-dot).
const LONG_DASH: Pattern = Pattern::Dashed(16, 4);

/// How one line is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LineStyle {
    color: RGBColor,
    pattern: Pattern,
    width: u32,
}

/// The reference the controller tracks (shaped setpoint, attitude command): black dashes on
/// top of the responses.
const REFERENCE: LineStyle = LineStyle { color: RGBColor(0, 0, 0), pattern: LONG_DASH, width: 2 };
/// The raw command: a thin grey guide under everything.
const RAW: LineStyle = LineStyle { color: RGBColor(150, 150, 150), pattern: SOLID, width: 1 };
/// Limit lines (tilt).
const LIMIT: LineStyle = LineStyle { color: RGBColor(200, 0, 0), pattern: Pattern::Dashed(6, 6), width: 1 };
/// Line width of a response.
const RESPONSE_W: u32 = 3;

/// Colours for labels the paper does not name, and for the four motors.
const FALLBACK: [RGBColor; 8] = [
    RGBColor(140, 86, 75),   // brown
    RGBColor(227, 119, 194), // pink
    RGBColor(127, 127, 127), // grey
    RGBColor(188, 189, 34),  // olive
    RGBColor(31, 119, 180),  // steel blue
    RGBColor(214, 39, 40),   // brick
    RGBColor(44, 160, 44),   // grass
    RGBColor(23, 190, 207),  // cyan
];

const MOTOR_COLORS: [RGBColor; 4] =
    [RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(31, 119, 180), RGBColor(255, 127, 14)];

/// The paper's legend (Figs. 8/9): pid red solid, pid-sogp green dashed, ibs orange dotted,
/// ibs-sogp blue solid, ibks turquoise solid, ibks-sogp purple dotted.
fn paper_style(label: &str) -> Option<LineStyle> {
    let key = label.trim().to_ascii_lowercase().replace('_', "-");
    let (color, pattern) = match key.as_str() {
        "pid" => (RGBColor(230, 0, 0), SOLID),
        "pid-sogp" => (RGBColor(0, 160, 0), DASHED),
        "ibs" => (RGBColor(255, 140, 0), DOTTED),
        "ibs-sogp" => (RGBColor(0, 0, 230), SOLID),
        "ibks" => (RGBColor(0, 190, 190), SOLID),
        "ibks-sogp" => (RGBColor(130, 0, 160), DOTTED),
        _ => return None,
    };
    Some(LineStyle { color, pattern, width: RESPONSE_W })
}

/// Styles for `runs` in order: the paper's for its labels, the fallback palette (solid) for the
/// others, in order of appearance. A single run is drawn solid in its colour (the patterns only
/// tell six controllers apart).
fn series_styles(runs: &[Series]) -> Vec<LineStyle> {
    if let [one] = runs {
        let style =
            paper_style(one.label).unwrap_or(LineStyle { color: FALLBACK[0], pattern: SOLID, width: 0 });
        return vec![LineStyle { pattern: SOLID, width: RESPONSE_W, ..style }];
    }
    let mut unknown = 0;
    runs.iter()
        .map(|s| {
            paper_style(s.label).unwrap_or_else(|| {
                let color = FALLBACK[unknown % FALLBACK.len()];
                unknown += 1;
                LineStyle { color, pattern: SOLID, width: RESPONSE_W }
            })
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Figure model: what to draw, independent of the backend.

#[derive(Debug, Clone)]
struct Line {
    label: String,
    style: LineStyle,
    /// Polylines in data coordinates; a break wherever a sample was not finite.
    segments: Vec<Vec<(f64, f64)>>,
}

#[derive(Debug, Clone)]
struct Panel {
    y_label: String,
    lines: Vec<Line>,
    /// A fixed y range (small multiples share one); `None`: from the data.
    y_range: Option<Range<f64>>,
}

impl Panel {
    fn new(y_label: &str, lines: Vec<Line>) -> Panel {
        Panel { y_label: y_label.into(), lines, y_range: None }
    }
}

#[derive(Debug, Clone)]
struct Figure {
    title: String,
    x_label: String,
    panels: Vec<Panel>,
    /// Legend entries, top to bottom.
    legend: Vec<(String, LineStyle)>,
    /// One metre as long on both axes (single panel).
    equal_aspect: bool,
    size: (u32, u32),
}

impl Figure {
    fn has_data(&self) -> bool {
        self.panels.iter().flat_map(|p| &p.lines).flat_map(|l| &l.segments).any(|s| !s.is_empty())
    }
}

/// At most about this many points per drawn line.
const MAX_POINTS: usize = 2000;

/// `(t, value(row))` for each row, split where a sample is non-finite and, for an angle that
/// wraps (`wrap` = its period), where it jumps by more than half a period; decimated.
fn time_line(rows: &[Row], value: impl Fn(&Row) -> f64, wrap: Option<f64>) -> Vec<Vec<(f64, f64)>> {
    let points = rows.iter().map(|r| (r.t_s, value(r)));
    let segments = split_segments(points, wrap);
    let bucket = rows.len().div_ceil(MAX_POINTS / 2).max(1);
    segments.into_iter().map(|s| decimate_min_max(&s, bucket)).collect()
}

/// `(x, y)` path (both from the row), split at non-finite samples, decimated by stride.
fn path_line(rows: &[Row], xy: impl Fn(&Row) -> (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let segments = split_segments(rows.iter().map(xy), None);
    let stride = rows.len().div_ceil(MAX_POINTS).max(1);
    segments.into_iter().map(|s| decimate_stride(&s, stride)).collect()
}

fn split_segments(points: impl Iterator<Item = (f64, f64)>, wrap: Option<f64>) -> Vec<Vec<(f64, f64)>> {
    let mut segments = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for (x, y) in points {
        let finite = x.is_finite() && y.is_finite();
        let jump = match (wrap, current.last()) {
            (Some(period), Some(&(_, prev))) => (y - prev).abs() > 0.5 * period,
            _ => false,
        };
        if (!finite || jump) && !current.is_empty() {
            segments.push(std::mem::take(&mut current));
        }
        if finite {
            current.push((x, y));
        }
    }
    if !current.is_empty() {
        segments.push(current);
    }
    segments
}

/// Keeps the first and last point and, of each bucket of `bucket` points, its minimum and maximum
/// in `y` (in their original order), so that peaks survive.
fn decimate_min_max(points: &[(f64, f64)], bucket: usize) -> Vec<(f64, f64)> {
    if bucket <= 2 || points.len() <= 2 {
        return points.to_vec();
    }
    let mut out = Vec::with_capacity(2 * points.len() / bucket + 2);
    out.push(points[0]);
    for chunk in points.chunks(bucket) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    if let Some(&last) = points.last() {
        out.push(last);
    }
    out
}

fn decimate_stride(points: &[(f64, f64)], stride: usize) -> Vec<(f64, f64)> {
    if stride <= 1 || points.len() <= 2 {
        return points.to_vec();
    }
    let mut out: Vec<(f64, f64)> = points.iter().step_by(stride).copied().collect();
    if let Some(&last) = points.last()
        && out.last() != Some(&last)
    {
        out.push(last);
    }
    out
}

/// Lines of `value` for each run, in the runs' styles.
fn run_lines(
    runs: &[Series],
    styles: &[LineStyle],
    value: impl Fn(&Row) -> f64 + Copy,
    wrap: Option<f64>,
) -> Vec<Line> {
    runs.iter()
        .zip(styles)
        .map(|(s, &style)| Line {
            label: s.label.to_string(),
            style,
            segments: time_line(s.rows, value, wrap),
        })
        .collect()
}

fn run_legend(runs: &[Series], styles: &[LineStyle]) -> Vec<(String, LineStyle)> {
    runs.iter().zip(styles).map(|(s, &style)| (s.label.to_string(), style)).collect()
}

/// Rows of the first run that has any; the references are drawn from them.
fn command_rows<'a>(runs: &[Series<'a>]) -> &'a [Row] {
    runs.iter().map(|s| s.rows).find(|r| !r.is_empty()).unwrap_or(&[])
}

const STACKED_SIZE: (u32, u32) = (1300, 1000);

/// A horizontal line at `y` over the time span of `rows`.
fn level_line(label: &str, style: LineStyle, rows: &[Row], y: f64) -> Line {
    let t = rows.iter().map(|r| r.t_s).filter(|t| t.is_finite());
    let (t0, t1) = t.clone().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| (a.min(t), b.max(t)));
    let segments = if t0 <= t1 { vec![vec![(t0, y), (t1, y)]] } else { Vec::new() };
    Line { label: label.into(), style, segments }
}

const SETPOINT_LABEL: &str = "setpoint (shaped)";
const RAW_LABEL: &str = "raw command";

fn position_figure(title: &str, runs: &[Series]) -> Figure {
    let styles = series_styles(runs);
    let refs = command_rows(runs);
    type Get = fn(&Row) -> f64;
    let axes: [(&str, Get, Get, Get); 3] = [
        ("North x [m]", |r| r.pos_ned_m[0], |r| r.setpoint_ned_m[0], |r| r.cmd_ned_m[0]),
        ("East y [m]", |r| r.pos_ned_m[1], |r| r.setpoint_ned_m[1], |r| r.cmd_ned_m[1]),
        ("altitude h = −z [m]", |r| -r.pos_ned_m[2], |r| -r.setpoint_ned_m[2], |r| -r.cmd_ned_m[2]),
    ];
    let panels = axes
        .iter()
        .map(|&(y_label, pos, sp, raw)| {
            // Drawn in this order: the guide under the responses, the reference on top.
            let mut lines =
                vec![Line { label: RAW_LABEL.into(), style: RAW, segments: time_line(refs, raw, None) }];
            lines.extend(run_lines(runs, &styles, pos, None));
            lines.push(Line {
                label: SETPOINT_LABEL.into(),
                style: REFERENCE,
                segments: time_line(refs, sp, None),
            });
            Panel::new(y_label, lines)
        })
        .collect();
    let mut legend = vec![(SETPOINT_LABEL.to_string(), REFERENCE), (RAW_LABEL.to_string(), RAW)];
    legend.extend(run_legend(runs, &styles));
    Figure {
        title: title.into(),
        x_label: "time t [s]".into(),
        panels,
        legend,
        equal_aspect: false,
        size: STACKED_SIZE,
    }
}

/// The swing's angle components from the vertical in the North–down and East–down planes
/// \[rad\]: the cable direction is `(sin α cos β, sin α sin β, cos α)` (NED), so each is within
/// ±α and both are continuous where β is not.
pub fn swing_components(alpha_rad: f64, beta_rad: f64) -> (f64, f64) {
    let (sa, ca) = alpha_rad.sin_cos();
    (f64::atan2(sa * beta_rad.cos(), ca), f64::atan2(sa * beta_rad.sin(), ca))
}

fn swing_figure(title: &str, runs: &[Series]) -> Figure {
    let styles = series_styles(runs);
    let beta_label = format!("azimuth β [deg] (α > {BETA_MIN_ALPHA_DEG}°)");
    let panels = vec![
        Panel::new("swing α [deg]", run_lines(runs, &styles, |r| r.alpha_rad.to_degrees(), None)),
        Panel::new(
            "swing North [deg]",
            run_lines(runs, &styles, |r| swing_components(r.alpha_rad, r.beta_rad).0.to_degrees(), None),
        ),
        Panel::new(
            "swing East [deg]",
            run_lines(runs, &styles, |r| swing_components(r.alpha_rad, r.beta_rad).1.to_degrees(), None),
        ),
        Panel {
            y_range: Some(-180.0..180.0),
            ..Panel::new(
                &beta_label,
                run_lines(
                    runs,
                    &styles,
                    |r| {
                        if r.alpha_rad.to_degrees() > BETA_MIN_ALPHA_DEG {
                            r.beta_rad.to_degrees()
                        } else {
                            f64::NAN
                        }
                    },
                    Some(360.0),
                ),
            )
        },
        Panel::new("payload mass [kg]", run_lines(runs, &styles, |r| r.payload_kg, None)),
    ];
    Figure {
        title: title.into(),
        x_label: "time t [s]".into(),
        panels,
        legend: run_legend(runs, &styles),
        equal_aspect: false,
        size: (1300, 1300),
    }
}

fn xy_figure(title: &str, runs: &[Series]) -> Figure {
    let styles = series_styles(runs);
    let refs = command_rows(runs);
    let mut lines = vec![Line {
        label: RAW_LABEL.into(),
        style: RAW,
        segments: path_line(refs, |r| (r.cmd_ned_m[1], r.cmd_ned_m[0])),
    }];
    lines.extend(runs.iter().zip(&styles).map(|(s, &style)| Line {
        label: s.label.to_string(),
        style,
        segments: path_line(s.rows, |r| (r.pos_ned_m[1], r.pos_ned_m[0])),
    }));
    lines.push(Line {
        label: SETPOINT_LABEL.into(),
        style: REFERENCE,
        segments: path_line(refs, |r| (r.setpoint_ned_m[1], r.setpoint_ned_m[0])),
    });
    let mut legend = vec![(SETPOINT_LABEL.to_string(), REFERENCE), (RAW_LABEL.to_string(), RAW)];
    legend.extend(run_legend(runs, &styles));
    Figure {
        title: title.into(),
        x_label: "East y [m]".into(),
        panels: vec![Panel::new("North x [m]", lines)],
        legend,
        equal_aspect: true,
        size: (1150, 1000),
    }
}

fn attitude_figure(title: &str, label: &str, rows: &[Row], tilt_max_deg: f64) -> Figure {
    let style = series_styles(&[Series { label, rows }])[0];
    let limit_label = format!("tilt limit ±{tilt_max_deg}°");
    let panels = ["roll φ [deg]", "pitch θ [deg]", "yaw ψ [deg]"]
        .iter()
        .enumerate()
        .map(|(i, y_label)| {
            let wrap = (i == 2).then_some(360.0);
            let mut lines = Vec::new();
            if i < 2 {
                lines.push(level_line(&limit_label, LIMIT, rows, tilt_max_deg));
                lines.push(level_line(&limit_label, LIMIT, rows, -tilt_max_deg));
            }
            lines.push(Line {
                label: label.into(),
                style,
                segments: time_line(rows, |r| r.euler_rad[i].to_degrees(), wrap),
            });
            lines.push(Line {
                label: "command".into(),
                style: REFERENCE,
                segments: time_line(rows, |r| r.euler_cmd_rad[i].to_degrees(), wrap),
            });
            Panel::new(y_label, lines)
        })
        .collect();
    Figure {
        title: title.into(),
        x_label: "time t [s]".into(),
        panels,
        legend: vec![("command".into(), REFERENCE), (label.to_string(), style), (limit_label, LIMIT)],
        equal_aspect: false,
        size: STACKED_SIZE,
    }
}

/// Small multiples: one panel per motor, command (the reference, black dashes) and rotor speed
/// (thick), both as fractions of ω_max, all four on one y range.
fn motors_figure(title: &str, rows: &[Row], omega_max_rad_s: f64) -> Figure {
    let speed = LineStyle { color: MOTOR_COLORS[2], pattern: SOLID, width: RESPONSE_W };
    let cmd = LineStyle { width: 1, ..REFERENCE };
    let mut panels: Vec<Panel> = (0..4)
        .map(|i| {
            Panel::new(
                &format!("motor {} [ω/ω_max]", i + 1),
                vec![
                    Line {
                        label: "rotor speed".into(),
                        style: speed,
                        segments: time_line(rows, |r| r.rotor_rad_s[i] / omega_max_rad_s, None),
                    },
                    Line {
                        label: "command".into(),
                        style: cmd,
                        segments: time_line(rows, |r| r.motor_cmd[i], None),
                    },
                ],
            )
        })
        .collect();
    let shared = padded_range(panels.iter().flat_map(|p| line_points(&p.lines)).map(|p| p.1), 0.0..1.0);
    for p in &mut panels {
        p.y_range = Some(shared.clone());
    }
    Figure {
        title: title.into(),
        x_label: "time t [s]".into(),
        panels,
        legend: vec![("command".into(), cmd), ("rotor speed".into(), speed)],
        equal_aspect: false,
        size: (1300, 1100),
    }
}

// ---------------------------------------------------------------------------------------------
// Ranges

/// Axis ranges stay within ±this: beyond it a run has diverged, and its line leaves the plot
/// at the edge. (plotters' tick search never ends on a range that is not finite.)
const RANGE_LIMIT: f64 = 1e12;

/// (min, max) of the finite values, each clamped to ±[`RANGE_LIMIT`]; `None` without any.
fn finite_extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.filter(|v| v.is_finite()).map(|v| v.clamp(-RANGE_LIMIT, RANGE_LIMIT)).fold(
        None,
        |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((f64::min(lo, v), f64::max(hi, v))),
        },
    )
}

/// Whether `lo..hi` is too narrow to draw, relative to its magnitude.
fn is_flat(lo: f64, hi: f64) -> bool {
    hi - lo <= 1e-9 * lo.abs().max(hi.abs()).max(1.0)
}

/// Range of the finite values in `values`, padded by 5 % of the span on each side; a constant
/// gets ±max(5 % of |value|, 0.5), no values `default`. Never empty, always finite.
fn padded_range(values: impl Iterator<Item = f64>, default: Range<f64>) -> Range<f64> {
    let Some((lo, hi)) = finite_extent(values) else {
        return default;
    };
    if is_flat(lo, hi) {
        let mid = 0.5 * (lo + hi);
        let half = (0.05 * mid.abs()).max(0.5);
        return mid - half..mid + half;
    }
    let pad = 0.05 * (hi - lo);
    lo - pad..hi + pad
}

/// Range of the finite values with no padding (time axes), else as [`padded_range`].
fn tight_range(values: impl Iterator<Item = f64> + Clone, default: Range<f64>) -> Range<f64> {
    match finite_extent(values.clone()) {
        Some((lo, hi)) if !is_flat(lo, hi) => lo..hi,
        _ => padded_range(values, default),
    }
}

/// Widens the shorter of the two ranges (about its centre) so that one data unit spans as many
/// pixels on both axes of a `w` × `h` pixel plot.
fn equal_aspect(x: Range<f64>, y: Range<f64>, w: u32, h: u32) -> (Range<f64>, Range<f64>) {
    let (w, h) = (f64::from(w.max(1)), f64::from(h.max(1)));
    let (sx, sy) = (x.end - x.start, y.end - y.start);
    let per_px = (sx / w).max(sy / h);
    if !per_px.is_finite() || per_px <= 0.0 {
        return (x, y);
    }
    let widen = |r: Range<f64>, span: f64| {
        let mid = 0.5 * (r.start + r.end);
        mid - 0.5 * span..mid + 0.5 * span
    };
    (widen(x, per_px * w), widen(y, per_px * h))
}

/// The time axis of a stacked figure: every panel's, so that the panels line up in time.
fn time_range(fig: &Figure) -> Range<f64> {
    tight_range(fig.panels.iter().flat_map(|p| line_points(&p.lines)).map(|p| p.0), 0.0..1.0)
}

/// The y range a panel is drawn with: its fixed range, or the data's, padded.
fn panel_y_range(panel: &Panel) -> Range<f64> {
    panel.y_range.clone().unwrap_or_else(|| padded_range(line_points(&panel.lines).map(|p| p.1), -1.0..1.0))
}

fn line_points(lines: &[Line]) -> impl Iterator<Item = &(f64, f64)> + Clone {
    lines.iter().flat_map(|l| &l.segments).flatten()
}

// ---------------------------------------------------------------------------------------------
// Drawing

/// The embedded font, DejaVu Sans (Bitstream Vera licence with public-domain DejaVu changes).
static FONT: &[u8] = include_bytes!("font/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn ensure_font() -> bool {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    *REGISTERED.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok())
}

fn render(path: &Path, fig: &Figure) -> Result<(), PlotError> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let svg = match ext.as_deref() {
        Some("png") => false,
        Some("svg") => true,
        _ => {
            return Err(PlotError::UnsupportedFormat { path: path.to_path_buf() });
        }
    };
    if !ensure_font() {
        return Err(PlotError::Font { path: path.to_path_buf() });
    }
    let drawn = if svg {
        draw_figure(SVGBackend::new(path, fig.size).into_drawing_area(), fig)
    } else {
        draw_figure(BitMapBackend::new(path, fig.size).into_drawing_area(), fig)
    };
    drawn.map_err(|message| PlotError::Draw { path: path.to_path_buf(), message })
}

type DrawResult<T, DB> = Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw_figure<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> Result<(), String> {
    draw_all(&root, fig).map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

const TITLE_PX: u32 = 26;
const DESC_PX: u32 = 18;
const TICK_PX: u32 = 14;
const LEGEND_PX: u32 = 17;
const Y_LABEL_AREA: u32 = 90;
const X_LABEL_AREA: u32 = 32;
const X_DESC_EXTRA: u32 = 26;
const MARGIN: u32 = 10;
const LEGEND_TEXT_X: u32 = 60;
const X_TICKS: usize = 12;
const Y_TICKS: usize = 6;

/// Tick labels with as many decimals as the tick step (1, 2 or 5 × 10^k, at most `max_ticks`
/// over `range`, as plotters chooses them) can need, and no "-0"; scientific from 10^6 on.
fn tick_format(range: &Range<f64>, max_ticks: usize) -> impl Fn(&f64) -> String + use<> {
    let min_step = (range.end - range.start) / max_ticks.max(1) as f64;
    let decimals = if min_step.is_finite() && min_step > 0.0 {
        (-min_step.log10().floor()).clamp(0.0, 12.0) as usize
    } else {
        1
    };
    let scientific = range.start.abs().max(range.end.abs()) >= 1e6;
    move |v: &f64| {
        if scientific {
            return format!("{v:.2e}");
        }
        let s = format!("{v:.decimals$}");
        match s.strip_prefix('-') {
            Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
            _ => s,
        }
    }
}

fn font(px: u32) -> TextStyle<'static> {
    (FAMILY, px).into_font().into()
}

fn draw_all<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> DrawResult<(), DB> {
    root.fill(&WHITE)?;
    let title = if fig.has_data() { fig.title.clone() } else { format!("{} (no data)", fig.title) };
    let (_, below_margin) = root.split_vertically(MARGIN);
    let body = below_margin.titled(&title, font(TITLE_PX))?;

    // Legend column at the right, as wide as its longest label.
    let legend_font = font(LEGEND_PX);
    let (w, h) = body.dim_in_pixel();
    let max_text_w = (w / 4).saturating_sub(LEGEND_TEXT_X + MARGIN);
    let mut entries = Vec::with_capacity(fig.legend.len());
    let mut text_w = 0;
    for (label, style) in &fig.legend {
        let label = fit_text(root, label, &legend_font, max_text_w)?;
        text_w = text_w.max(root.estimate_text_size(&label, &legend_font)?.0);
        entries.push((label, *style));
    }
    let legend_w = text_w + LEGEND_TEXT_X + 2 * MARGIN;
    let (plots, legend) = body.split_horizontally(w.saturating_sub(legend_w));
    draw_legend(&legend, &entries, &legend_font)?;

    // Panels stacked, the bottom one taller by the room its time-axis caption takes.
    let n = fig.panels.len().max(1) as u32;
    let panel_h = h.saturating_sub(X_DESC_EXTRA) / n;
    let breaks: Vec<i32> = (1..n).map(|i| (i * panel_h) as i32).collect();
    let areas = plots.split_by_breakpoints::<i32, i32, _, _>([], breaks);
    for (i, (panel, area)) in fig.panels.iter().zip(&areas).enumerate() {
        let bottom = i + 1 == fig.panels.len();
        draw_panel(area, fig, panel, bottom)?;
    }
    Ok(())
}

/// `text`, shortened with an ellipsis until it is at most `max_w` pixels wide.
fn fit_text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    style: &TextStyle,
    max_w: u32,
) -> DrawResult<String, DB> {
    if area.estimate_text_size(text, style)?.0 <= max_w {
        return Ok(text.to_string());
    }
    let mut chars: Vec<char> = text.chars().collect();
    while !chars.is_empty() {
        chars.pop();
        let short: String = chars.iter().chain(['…'].iter()).collect();
        if area.estimate_text_size(&short, style)?.0 <= max_w {
            return Ok(short);
        }
    }
    Ok("…".to_string())
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, LineStyle)],
    style: &TextStyle,
) -> DrawResult<(), DB> {
    let style = style.pos(Pos::new(HPos::Left, VPos::Center));
    let row_h = 28;
    let top = MARGIN as i32 + 14;
    for (i, (label, line)) in entries.iter().enumerate() {
        let y = top + i as i32 * row_h;
        draw_line(area, &[(8, y), (52, y)], *line)?;
        area.draw(&Text::new(label.as_str(), (LEGEND_TEXT_X as i32, y), style.clone()))?;
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    fig: &Figure,
    panel: &Panel,
    bottom: bool,
) -> DrawResult<(), DB> {
    let mut x = if fig.equal_aspect {
        padded_range(line_points(&panel.lines).map(|p| p.0), -1.0..1.0)
    } else {
        time_range(fig)
    };
    let mut y = panel_y_range(panel);
    let x_area = if bottom { X_LABEL_AREA + X_DESC_EXTRA } else { X_LABEL_AREA };
    let builder = |x: Range<f64>, y: Range<f64>| {
        ChartBuilder::on(area)
            .margin(MARGIN)
            .margin_right(2 * MARGIN)
            .x_label_area_size(x_area)
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(x, y)
    };
    if fig.equal_aspect {
        let (pw, ph) = builder(x.clone(), y.clone())?.plotting_area().dim_in_pixel();
        (x, y) = equal_aspect(x, y, pw, ph);
    }
    let x_fmt = tick_format(&x, X_TICKS);
    let y_fmt = tick_format(&y, Y_TICKS);
    let (x_range, y_range) = (x.clone(), y.clone());
    let mut chart = builder(x, y)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(X_TICKS)
        .y_labels(Y_TICKS)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .y_desc(panel.y_label.as_str())
        .label_style(font(TICK_PX))
        .axis_desc_style(font(DESC_PX))
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(242, 242, 242));
    if bottom {
        mesh.x_desc(fig.x_label.as_str());
    }
    mesh.draw()?;
    // Points are clamped to the axes: all are in range but those beyond ±RANGE_LIMIT, and far
    // out of range plotters' i32 pixel arithmetic would overflow.
    let plot = chart.plotting_area();
    let clamp = |v: f64, r: &Range<f64>| v.max(r.start).min(r.end);
    for line in &panel.lines {
        for seg in &line.segments {
            let pts: Vec<(f64, f64)> =
                seg.iter().map(|&(px, py)| (clamp(px, &x_range), clamp(py, &y_range))).collect();
            draw_line(plot, &pts, line.style)?;
        }
    }
    Ok(())
}

/// Draws the polyline `points` (coordinates of `area`) in `style`; a lone point as a dot.
fn draw_line<DB: DrawingBackend, CT: CoordTranslate>(
    area: &DrawingArea<DB, CT>,
    points: &[CT::From],
    style: LineStyle,
) -> DrawResult<(), DB>
where
    CT::From: Clone + 'static,
{
    let shape = ShapeStyle { color: style.color.to_rgba(), filled: false, stroke_width: style.width };
    let pts = points.iter().cloned();
    match (points, style.pattern) {
        // A one-row run, or one sample between gaps.
        ([p], _) => area.draw(&Circle::new(p.clone(), style.width + 1, shape.filled())),
        (_, Pattern::Solid) => area.draw(&PathElement::new(pts.collect::<Vec<_>>(), shape)),
        (_, Pattern::Dashed(on, off)) => area.draw(&DashedPathElement::new(pts, on, off, shape)),
        (_, Pattern::Dotted(every)) => {
            let r = style.width.div_ceil(2);
            area.draw(&DottedPathElement::new(pts, 0, every, move |c| Circle::new(c, r, shape.filled())))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    const PNG_SIGNATURE: &[u8] = &[0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

    /// A fresh, empty scratch directory for one test.
    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("plumb-plot-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    }

    /// Removes a test's directory unless PLUMB_KEEP_PLOTS is set (to look at the figures).
    fn done(dir: &Path) {
        if std::env::var_os("PLUMB_KEEP_PLOTS").is_none() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }

    fn assert_png(path: &Path) {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(bytes.starts_with(PNG_SIGNATURE), "{} is not a PNG", path.display());
        assert!(bytes.len() > 10_000, "{} is only {} bytes", path.display(), bytes.len());
    }

    /// 100 Hz for `secs`: first-order steps in x (at 1 s), y (at 3 s) and altitude (at 5 s) with a
    /// time constant that depends on `k`, a decaying payload swing and a tank that empties.
    fn synthetic(k: usize, secs: f64) -> Vec<Row> {
        let tau = 0.6 + 0.25 * k as f64;
        let n = (secs * 100.0) as usize;
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.01;
                let step = |t0: f64, amp: f64| {
                    if t < t0 {
                        (0.0, 0.0)
                    } else {
                        let s = (t - t0) / tau;
                        let over = 0.08 * (k as f64) * (-s).exp() * (3.0 * s).sin();
                        (amp * (1.0 - (-s).exp() + over), amp)
                    }
                };
                let (x, cx) = step(1.0, 5.0);
                let (y, cy) = step(3.0, 5.0);
                let (h, ch) = step(5.0, 5.0);
                let alpha = (12.0 - k as f64).to_radians()
                    * (-0.08 * t).exp()
                    * (2.0 * std::f64::consts::PI * t / 1.8).sin().abs();
                let beta = ((0.7 + 0.05 * k as f64) * t).sin() * 3.0;
                let beta =
                    (beta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
                let motor = 0.55 + 0.05 * (2.0 * t).sin();
                Row {
                    t_s: t,
                    pos_ned_m: [x, y, -h],
                    cmd_ned_m: [cx, cy, -ch],
                    setpoint_ned_m: [cx, cy, -ch],
                    euler_rad: [0.1 * (t).sin(), -0.1 * (t).cos(), 0.02 * t],
                    euler_cmd_rad: [0.11 * (t).sin(), -0.11 * (t).cos(), 0.02 * t],
                    motor_cmd: [motor, motor + 0.01, motor - 0.01, motor + 0.02],
                    rotor_rad_s: [motor * 900.0, motor * 905.0, motor * 895.0, motor * 910.0],
                    alpha_rad: alpha,
                    beta_rad: beta,
                    payload_kg: (10.0 - 0.25 * (t - 2.0).max(0.0)).max(0.0),
                    ..Row::default()
                }
            })
            .collect()
    }

    const LABELS: [&str; 6] = ["pid", "pid-sogp", "ibs", "ibs-sogp", "ibks", "ibks-sogp"];

    fn six_runs() -> Vec<Vec<Row>> {
        (0..6).map(|k| synthetic(k, 40.0)).collect()
    }

    fn series(runs: &[Vec<Row>]) -> Vec<Series<'_>> {
        runs.iter().zip(LABELS).map(|(rows, label)| Series { label, rows }).collect()
    }

    /// The row drawn at time `t` (the synthetic runs sample at 100 Hz from 0).
    fn row_at(rows: &[Row], t: f64) -> &Row {
        let r = &rows[(t / 0.01).round() as usize];
        assert_eq!(r.t_s, t, "a drawn point is a sample");
        r
    }

    fn find<'a>(traces: &'a [Trace], figure: &str, panel: &str, label: &str) -> Vec<&'a Trace> {
        traces
            .iter()
            .filter(|t| t.figure == figure && t.panel.starts_with(panel) && t.label == label)
            .collect()
    }

    /// A run whose shaped setpoint lags the raw step, as spraying's prefilter does.
    fn shaped_run() -> Vec<Row> {
        let mut rows = synthetic(1, 20.0);
        for r in &mut rows {
            let s = ((r.t_s - 1.0) / 0.8).max(0.0);
            r.setpoint_ned_m[0] = 5.0 * (1.0 - (-s).exp());
        }
        rows
    }

    #[test]
    fn position_reference_is_the_shaped_setpoint_and_the_raw_command_a_guide() {
        let rows = shaped_run();
        let traces = single_run_traces("pid", &rows, &RunLimits::default());
        let sp = find(&traces, "position", "North", SETPOINT_LABEL);
        let raw = find(&traces, "position", "North", RAW_LABEL);
        let resp = find(&traces, "position", "North", "pid");
        assert_eq!((sp.len(), raw.len(), resp.len()), (1, 1, 1));
        for &(t, y) in &sp[0].points {
            assert_eq!(y, row_at(&rows, t).setpoint_ned_m[0]);
        }
        for &(t, y) in &raw[0].points {
            assert_eq!(y, row_at(&rows, t).cmd_ned_m[0]);
        }
        for &(t, y) in &resp[0].points {
            assert_eq!(y, row_at(&rows, t).pos_ned_m[0]);
        }
        // The two references differ where the shaping acts (1.5 s: raw 5 m, shaped 2.3 m).
        let at = |tr: &Trace, t: f64| tr.points.iter().find(|p| (p.0 - t).abs() < 0.2).map(|p| p.1);
        assert!(at(sp[0], 1.5).unwrap() < 3.0 && at(raw[0], 1.5).unwrap() == 5.0);
        // Altitude is drawn as h = −z; the reference is on top (last), the guide at the bottom.
        let h = find(&traces, "position", "altitude", SETPOINT_LABEL);
        assert!(h[0].points.iter().all(|&(t, y)| y == -row_at(&rows, t).setpoint_ned_m[2]));
        let north: Vec<&str> =
            traces.iter().filter(|t| t.panel.starts_with("North")).map(|t| t.label.as_str()).collect();
        assert_eq!(north, [RAW_LABEL, "pid", SETPOINT_LABEL]);
        // A single run is solid and thick whatever its paper pattern.
        let fig = position_figure("", &[Series { label: "ibs", rows: &rows }]);
        let style = fig.panels[0].lines[1].style;
        assert_eq!((style.pattern, style.width), (SOLID, RESPONSE_W));
        const { assert!(RAW.width < RESPONSE_W) };
        // Six runs: six responses and one pair of references per panel.
        let runs = six_runs();
        let all = compare_traces(&series(&runs));
        assert_eq!(all.iter().filter(|t| t.figure == "position" && t.panel.starts_with("East")).count(), 8);
    }

    #[test]
    fn swing_components_are_the_cable_angles_in_the_north_and_east_planes() {
        let a = 10f64.to_radians();
        let close =
            |(n, e): (f64, f64), (n0, e0): (f64, f64)| (n - n0).abs() < 1e-12 && (e - e0).abs() < 1e-12;
        assert!(close(swing_components(a, 0.0), (a, 0.0)), "payload North of the vehicle");
        assert!(close(swing_components(a, 90f64.to_radians()), (0.0, a)));
        assert!(close(swing_components(a, std::f64::consts::PI), (-a, 0.0)));
        assert!(close(swing_components(0.0, 1.234), (0.0, 0.0)), "β is irrelevant at the vertical");
        // 45° azimuth: tan θ_N = tan α cos 45°.
        let (n, e) = swing_components(a, 45f64.to_radians());
        assert!((n.tan() - a.tan() * 0.5f64.sqrt()).abs() < 1e-12 && (n - e).abs() < 1e-12);
    }

    #[test]
    fn swing_figure_bounds_the_components_by_alpha_and_draws_beta_only_where_alpha_defines_it() {
        let rows = synthetic(1, 20.0);
        let traces = single_run_traces("pid", &rows, &RunLimits::default());
        for panel in ["swing North", "swing East"] {
            let t = find(&traces, "swing", panel, "pid");
            assert_eq!(t.len(), 1);
            assert!(t[0].points.len() > 100);
            for &(time, y) in &t[0].points {
                let alpha = row_at(&rows, time).alpha_rad.to_degrees();
                assert!(y.abs() <= alpha + 1e-9, "{panel} {y} > α {alpha} at {time}");
            }
        }
        // The synthetic β swings through ±180°: the components stay continuous there.
        let north = &find(&traces, "swing", "swing North", "pid")[0].points;
        assert!(north.windows(2).all(|w| (w[1].1 - w[0].1).abs() < 5.0), "no jumps");
        let beta = find(&traces, "swing", "azimuth", "pid");
        assert!(!beta[0].points.is_empty());
        for &(time, _) in &beta[0].points {
            assert!(row_at(&rows, time).alpha_rad.to_degrees() > BETA_MIN_ALPHA_DEG);
        }
        assert!(rows.iter().any(|r| r.alpha_rad.to_degrees() <= BETA_MIN_ALPHA_DEG), "the gaps exist");
        let alpha = find(&traces, "swing", "swing α", "pid");
        let peak = rows.iter().map(|r| r.alpha_rad.to_degrees()).fold(0.0, f64::max);
        assert_eq!(alpha[0].points.iter().map(|p| p.1).fold(0.0, f64::max), peak, "the peak survives");
    }

    #[test]
    fn attitude_has_tilt_limit_lines_and_motors_are_small_multiples_on_one_scale() {
        let rows = synthetic(1, 20.0);
        let limits = RunLimits { tilt_max_deg: 30.0, omega_max_rad_s: 1000.0 };
        let traces = single_run_traces("pid", &rows, &limits);
        for panel in ["roll", "pitch"] {
            let lim = find(&traces, "attitude", panel, "tilt limit ±30°");
            let mut levels: Vec<f64> = lim.iter().flat_map(|t| t.points.iter().map(|p| p.1)).collect();
            levels.dedup();
            assert_eq!(levels, [30.0, -30.0], "{panel}");
            let (t0, t1) = (rows[0].t_s, rows[rows.len() - 1].t_s);
            assert!(
                lim.iter().all(|t| t.points.first().unwrap().0 == t0 && t.points.last().unwrap().0 == t1)
            );
            let r = &lim[0].y_range;
            assert!(r.start < -30.0 && r.end > 30.0, "{panel}: the limits are in view: {r:?}");
        }
        assert!(find(&traces, "attitude", "yaw", "tilt limit ±30°").is_empty());
        let motors: Vec<&Trace> = traces.iter().filter(|t| t.figure == "motors").collect();
        assert_eq!(motors.len(), 8, "four panels of two lines");
        for i in 0..4 {
            let panel = format!("motor {}", i + 1);
            let speed = find(&traces, "motors", &panel, "rotor speed");
            let cmd = find(&traces, "motors", &panel, "command");
            assert_eq!((speed.len(), cmd.len()), (1, 1));
            assert!(speed[0].points.iter().all(|&(t, y)| y == row_at(&rows, t).rotor_rad_s[i] / 1000.0));
            assert!(cmd[0].points.iter().all(|&(t, y)| y == row_at(&rows, t).motor_cmd[i]));
            assert_eq!(speed[0].y_range, motors[0].y_range, "one scale for all four");
        }
        // The shared range holds every motor's extremes.
        let hi = rows.iter().flat_map(|r| r.motor_cmd).fold(0.0, f64::max);
        assert!(motors[0].y_range.end > hi);
    }

    #[test]
    fn position_vs_command_writes_a_png_of_six_runs() {
        let dir = scratch("position");
        let runs = six_runs();
        let path = dir.join("position.png");
        let start = Instant::now();
        position_vs_command(&path, "Step commands, 5 m per axis", &series(&runs)).unwrap();
        eprintln!("position_vs_command: {:?}", start.elapsed());
        assert_png(&path);
        done(&dir);
    }

    #[test]
    fn swing_and_mass_writes_a_png_of_six_runs() {
        let dir = scratch("swing");
        let runs = six_runs();
        let path = dir.join("swing.png");
        swing_and_mass(&path, "Payload swing and mass", &series(&runs)).unwrap();
        assert_png(&path);
        done(&dir);
    }

    #[test]
    fn xy_path_writes_png_and_svg() {
        let dir = scratch("xy");
        let runs = six_runs();
        let png = dir.join("xy.png");
        xy_path(&png, "Spraying path, top view", &series(&runs)).unwrap();
        assert_png(&png);
        let svg = dir.join("xy.svg");
        xy_path(&svg, "Spraying path, top view", &series(&runs)).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.trim_start().starts_with("<svg"), "not an SVG");
        assert!(text.len() > 10_000 && text.contains("ibks-sogp"));
        done(&dir);
    }

    #[test]
    fn single_run_writes_four_pngs() {
        let dir = scratch("single").join("out");
        let rows = synthetic(1, 20.0);
        let paths = single_run(
            &dir,
            "step-x-pid-sogp",
            "png",
            "step-x / pid-sogp",
            "pid-sogp",
            &rows,
            &RunLimits::default(),
        )
        .unwrap();
        let names: Vec<_> =
            paths.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(
            names,
            [
                "step-x-pid-sogp-position.png",
                "step-x-pid-sogp-attitude.png",
                "step-x-pid-sogp-motors.png",
                "step-x-pid-sogp-swing.png"
            ]
        );
        for p in &paths {
            assert_eq!(p.parent(), Some(dir.as_path()));
            assert_png(p);
        }
        done(dir.parent().unwrap());
    }

    #[test]
    fn unwritable_or_unknown_paths_are_errors_not_panics() {
        let runs = six_runs();
        let s = series(&runs);
        let missing = std::env::temp_dir()
            .join(format!("plumb-plot-{}-no-such-dir", std::process::id()))
            .join("deeper");
        let err = position_vs_command(&missing.join("p.png"), "t", &s).unwrap_err();
        assert!(matches!(err, PlotError::Draw { .. }), "{err:?}");
        let text = err.to_string();
        assert!(text.contains("p.png") && !text.contains('\n'), "{text}");
        assert!(xy_path(&missing.join("p.svg"), "t", &s).is_err());
        let err = swing_and_mass(&missing.join("p.pdf"), "t", &s).unwrap_err();
        assert!(matches!(err, PlotError::UnsupportedFormat { .. }), "{err}");
        assert!(swing_and_mass(Path::new("no-extension"), "t", &s).is_err());
        // A directory that cannot be created: below a regular file.
        let dir = scratch("unwritable");
        let file = dir.join("file");
        std::fs::write(&file, b"x").unwrap();
        let err = single_run(&file.join("out"), "t", "png", "t", "pid", &runs[0], &RunLimits::default())
            .unwrap_err();
        assert!(matches!(err, PlotError::Io { .. }), "{err:?}");
        assert!(err.to_string().contains("file"));
        done(&dir);
    }

    /// Chosen behaviour: no data still gives a valid (empty) figure titled "... (no data)".
    #[test]
    fn empty_series_give_valid_empty_plots() {
        let dir = scratch("empty");
        let none: [Series; 0] = [];
        let empty = [Series { label: "pid", rows: &[] }];
        for (i, runs) in [&none[..], &empty[..]].iter().enumerate() {
            let p = dir.join(format!("pos{i}.png"));
            position_vs_command(&p, "empty", runs).unwrap();
            assert_png(&p);
            let p = dir.join(format!("swing{i}.png"));
            swing_and_mass(&p, "empty", runs).unwrap();
            assert_png(&p);
            let p = dir.join(format!("xy{i}.png"));
            xy_path(&p, "empty", runs).unwrap();
            assert_png(&p);
        }
        let paths =
            single_run(&dir.join("single"), "empty", "svg", "empty", "pid", &[], &RunLimits::default())
                .unwrap();
        assert_eq!(paths.len(), 4);
        assert!(!position_figure("e", &empty).has_data());
        done(&dir);
    }

    #[test]
    fn constant_non_finite_and_odd_labels_do_not_panic() {
        let dir = scratch("odd");
        let mut rows = vec![Row::default(); 50];
        for (i, r) in rows.iter_mut().enumerate() {
            r.t_s = i as f64 * 0.01;
            r.payload_kg = 10.0;
        }
        rows[10].pos_ned_m = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        rows[11].t_s = f64::NAN;
        rows[12].alpha_rad = f64::NAN;
        let mut huge = rows.clone();
        huge[20].pos_ned_m = [f64::MAX, -f64::MAX, 1e300];
        huge[21].pos_ned_m = [-f64::MAX, f64::MAX, -1e300];
        huge[22].alpha_rad = 1e300;
        let single = [Row { t_s: 3.0, ..Row::default() }];
        let all_nan =
            [Row { t_s: f64::NAN, pos_ned_m: [f64::NAN; 3], cmd_ned_m: [f64::NAN; 3], ..Row::default() }; 5];
        let runs = [
            Series { label: "constant", rows: &rows },
            Series { label: "one row", rows: &single },
            Series { label: "all NaN", rows: &all_nan },
            Series { label: "a rather long label for an experimental controller", rows: &rows },
            Series { label: "huge", rows: &huge },
        ];
        position_vs_command(&dir.join("p.png"), "odd", &runs).unwrap();
        swing_and_mass(&dir.join("s.png"), "odd", &runs).unwrap();
        xy_path(&dir.join("x.png"), "odd", &runs).unwrap();
        single_run(&dir.join("one"), "odd", "png", "odd", "", &single, &RunLimits::default()).unwrap();
        single_run(&dir.join("nan"), "odd", "png", "odd", "x", &all_nan, &RunLimits::default()).unwrap();
        for f in ["p.png", "s.png", "x.png"] {
            assert_png(&dir.join(f));
        }
        done(&dir);
    }

    #[test]
    fn ranges_are_never_empty() {
        let r = padded_range([2.0, 2.0].into_iter(), 0.0..1.0);
        assert!(r.start < 2.0 && r.end > 2.0);
        let r = padded_range([0.0].into_iter(), 0.0..1.0);
        assert_eq!(r, -0.5..0.5);
        let r = padded_range([10.0].into_iter(), 0.0..1.0);
        assert_eq!(r, 9.5..10.5);
        assert_eq!(padded_range(std::iter::empty(), -1.0..1.0), -1.0..1.0);
        assert_eq!(padded_range([f64::NAN, f64::INFINITY].into_iter(), -1.0..1.0), -1.0..1.0);
        let r = padded_range([0.0, 10.0, f64::NAN].into_iter(), 0.0..1.0);
        assert_eq!(r, -0.5..10.5);
        let r = padded_range([f64::MAX, f64::MIN].into_iter(), 0.0..1.0);
        assert_eq!(r, -1.1 * RANGE_LIMIT..1.1 * RANGE_LIMIT);
        let r = padded_range([1e300].into_iter(), 0.0..1.0);
        assert_eq!(r, 0.95 * RANGE_LIMIT..1.05 * RANGE_LIMIT);
        assert_eq!(tight_range([0.0, 40.0].into_iter(), 0.0..1.0), 0.0..40.0);
        assert_eq!(tight_range([3.0].into_iter(), 0.0..1.0), 2.5..3.5);
    }

    #[test]
    fn equal_aspect_gives_the_same_metres_per_pixel() {
        let (x, y) = equal_aspect(0.0..10.0, 0.0..2.0, 500, 400);
        let (mx, my) = ((x.end - x.start) / 500.0, (y.end - y.start) / 400.0);
        assert!((mx - my).abs() < 1e-12 && x == (0.0..10.0));
        assert!((y.start + y.end - 2.0).abs() < 1e-12, "centred");
        let (x, y) = equal_aspect(0.0..1.0, -50.0..50.0, 800, 400);
        assert_eq!(y, -50.0..50.0);
        assert!(((x.end - x.start) / 800.0 - 100.0 / 400.0).abs() < 1e-12);
    }

    #[test]
    fn lines_are_decimated_but_keep_peaks_and_break_at_gaps() {
        let mut rows = synthetic(0, 40.0);
        rows[1234].pos_ned_m[0] = 99.0; // a one-sample spike
        rows[2000].pos_ned_m[0] = f64::NAN;
        let segs = time_line(&rows, |r| r.pos_ned_m[0], None);
        assert_eq!(segs.len(), 2, "a gap at the NaN");
        let n: usize = segs.iter().map(Vec::len).sum();
        assert!(n <= MAX_POINTS + 8, "{n} points");
        assert!(segs.iter().flatten().any(|p| p.1 == 99.0), "the spike survives");
        assert_eq!(segs[0][0], (0.0, 0.0));
        assert_eq!(segs[1].last().unwrap().0, rows.last().unwrap().t_s);
        let path = path_line(&rows, |r| (r.pos_ned_m[1], r.pos_ned_m[0]));
        assert!(path.iter().map(Vec::len).sum::<usize>() <= MAX_POINTS + 2);
        // Short runs are drawn as they are.
        let short = synthetic(0, 5.0);
        assert_eq!(time_line(&short, |r| r.t_s, None)[0].len(), short.len());
    }

    #[test]
    fn wrapping_angles_break_instead_of_drawing_a_vertical_jump() {
        let pts = [(0.0, 170.0), (1.0, 179.0), (2.0, -179.0), (3.0, -170.0)];
        let segs = split_segments(pts.into_iter(), Some(360.0));
        assert_eq!(segs.len(), 2);
        assert_eq!(split_segments(pts.into_iter(), None).len(), 1);
    }

    #[test]
    fn paper_labels_get_the_paper_styles() {
        let runs: Vec<Series> =
            ["pid", "PID_SOGP", "ibs", "mystery", "ibs-sogp", "ibks", "ibks-sogp", "other"]
                .into_iter()
                .map(|label| Series { label, rows: &[] })
                .collect();
        let s = series_styles(&runs);
        assert_eq!(s[0].color, RGBColor(230, 0, 0));
        assert_eq!((s[1].color, s[1].pattern), (RGBColor(0, 160, 0), DASHED));
        assert_eq!(s[2].pattern, DOTTED);
        assert_eq!(s[3].color, FALLBACK[0]);
        assert_eq!(s[4].color, RGBColor(0, 0, 230));
        assert_eq!(s[5].color, RGBColor(0, 190, 190));
        assert_eq!(s[6].pattern, DOTTED);
        assert_eq!(s[7].color, FALLBACK[1]);
    }

    #[test]
    fn tick_labels_have_the_step_s_decimals_and_no_negative_zero() {
        let f = tick_format(&(-0.5..0.5), Y_TICKS);
        assert_eq!(f(&-0.0), "0.0");
        assert_eq!(f(&-1e-17), "0.0");
        assert_eq!(f(&0.30000000000000004), "0.3");
        assert_eq!(f(&-0.4), "-0.4");
        let f = tick_format(&(0.0..40.0), X_TICKS);
        assert_eq!((f(&5.0), f(&35.0)), ("5".to_string(), "35".to_string()));
        assert_eq!(tick_format(&(0.48..0.62), Y_TICKS)(&0.55), "0.55");
        assert_eq!(tick_format(&(0.0..0.0), Y_TICKS)(&1.0), "1.0");
        assert_eq!(tick_format(&(0.0..4e7), Y_TICKS)(&2e7), "2.00e7");
    }

    #[test]
    fn errors_display_on_one_line() {
        let e = PlotError::Draw { path: PathBuf::from("/x/y.png"), message: "bad\nthing".into() };
        assert_eq!(e.to_string(), "cannot draw plot /x/y.png: bad thing");
        let e = PlotError::Io { path: PathBuf::from("/x"), source: std::io::Error::other("nope") };
        assert!(std::error::Error::source(&e).is_some());
    }
}
