//! Text output: the summary of one run and the comparison tables laid out like the paper's
//! Tables 2 and 4, with our error metrics beside the paper's signal metrics.

use std::fmt::Write as _;

use crate::metrics::AxisMetrics;
use crate::paper;
use crate::runner::Summary;

const AXIS_NAMES: [&str; 3] = ["X (North)", "Y (East)", "Z (altitude)"];

fn opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "—".into(),
    }
}

fn axis_of(s: &Summary, i: usize) -> &AxisMetrics {
    match i {
        0 => &s.axes.x,
        1 => &s.axes.y,
        _ => &s.axes.z,
    }
}

/// The readable summary of `run`.
pub fn run_summary(s: &Summary) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{} with {}: {:.1} s simulated at {:.0}x real time",
        s.scenario, s.controller, s.sim_time_s, s.realtime_factor
    );
    let _ = writeln!(
        o,
        "{:<13} {:>7} {:>9} {:>9} {:>8} {:>8} {:>7} {:>9} {:>9}",
        "axis", "RMS m", "errRMS m", "IAE m·s", "OS %", "US %", "rise s", "settle s", "arrive s"
    );
    for (i, name) in AXIS_NAMES.iter().enumerate() {
        let a = axis_of(s, i);
        let _ = writeln!(
            o,
            "{:<13} {:>7.3} {:>9.3} {:>9.3} {:>8} {:>8} {:>7} {:>9} {:>9}",
            name,
            a.rms_m,
            a.error_rms_m,
            a.iae_m_s,
            opt(a.overshoot_pct, 2),
            opt(a.undershoot_pct, 2),
            opt(a.rise_time_s, 3),
            opt(a.settling_time_s, 2),
            opt(a.arrival_s, 2)
        );
    }
    let _ = writeln!(
        o,
        "swing peak {:.2}°, residual (last 2 s) {:.2}°; tilt max {:.1}° (roll/pitch {:.1}°), \
         attitude p-p last 2 s {:.2}°",
        s.swing.peak_deg,
        s.swing.residual_deg,
        s.tilt_max_deg,
        s.roll_pitch_max_deg,
        s.attitude_pp_last2s_deg
    );
    let _ = writeln!(
        o,
        "final position error {:.3} m horizontal, {:.3} m vertical; payload at end {:.2} kg",
        s.final_pos_error_m.horizontal, s.final_pos_error_m.vertical, s.final_payload_kg
    );
    if let Some(g) = s.sogp {
        let _ = writeln!(
            o,
            "SOGP: basis {:?} of {} per axis, {} updates, {} rejected, {} resets",
            g.basis_vectors, g.budget, g.updates, g.rejects, g.resets
        );
    }
    if !s.all_finite {
        let _ = writeln!(o, "WARNING: a logged value was not finite");
    }
    o
}

/// The comparison table of `compare`: for every axis with a commanded move, one row per
/// controller, ours beside the paper's where the paper has the figure.
pub fn compare_table(scenario: &str, runs: &[Summary]) -> String {
    let mut o = String::new();
    let tables = match scenario {
        "spraying" => "paper Table 4",
        s if s.starts_with("payload-step") => "paper Table 2",
        _ => "no paper table",
    };
    let _ = writeln!(o, "{scenario}: ours (paper) — {tables}; RMS is of the signal, as in the paper");
    for (i, name) in AXIS_NAMES.iter().enumerate() {
        if runs.iter().all(|s| axis_of(s, i).rise_time_s.is_none() && axis_of(s, i).overshoot_pct.is_none()) {
            continue;
        }
        let _ = writeln!(o, "\n{name}");
        let _ = writeln!(
            o,
            "{:<10} {:>16} {:>18} {:>18} {:>16} | {:>8} {:>8} {:>8}",
            "", "RMS m", "overshoot %", "undershoot %", "rise s", "errRMS m", "IAE m·s", "settle s"
        );
        for s in runs {
            let a = axis_of(s, i);
            let p = paper::lookup(scenario, i, s.controller);
            let pair = |ours: Option<f64>, theirs: Option<Option<f64>>, d: usize| match theirs {
                Some(t) => format!("{} ({})", opt(ours, d), opt(t, d)),
                None => opt(ours, d),
            };
            let _ = writeln!(
                o,
                "{:<10} {:>16} {:>18} {:>18} {:>16} | {:>8.3} {:>8.3} {:>8}",
                s.controller,
                pair(Some(a.rms_m), p.map(|p| Some(p.rms_m)), 3),
                pair(a.overshoot_pct, p.map(|p| p.overshoot_pct), 2),
                pair(a.undershoot_pct, p.map(|p| p.undershoot_pct), 2),
                pair(a.rise_time_s, p.map(|p| p.rise_time_s), 3),
                a.error_rms_m,
                a.iae_m_s,
                opt(a.settling_time_s, 2)
            );
        }
    }
    let _ = writeln!(
        o,
        "\n{:<10} {:>11} {:>10} {:>9} {:>8} {:>8} {:>8} {:>8} {:>12} {:>8}",
        "",
        "swing peak°",
        "residual°",
        "tilt max°",
        "att pp°",
        "arrive x",
        "arrive y",
        "arrive z",
        "IAE x+y+z",
        "RTF"
    );
    for s in runs {
        let iae = s.axes.x.iae_m_s + s.axes.y.iae_m_s + s.axes.z.iae_m_s;
        let _ = writeln!(
            o,
            "{:<10} {:>11.2} {:>10.2} {:>9.1} {:>8.2} {:>8} {:>8} {:>8} {:>12.3} {:>8.0}",
            s.controller,
            s.swing.peak_deg,
            s.swing.residual_deg,
            s.tilt_max_deg,
            s.attitude_pp_last2s_deg,
            opt(s.axes.x.arrival_s, 2),
            opt(s.axes.y.arrival_s, 2),
            opt(s.axes.z.arrival_s, 2),
            iae,
            s.realtime_factor
        );
    }
    o
}
