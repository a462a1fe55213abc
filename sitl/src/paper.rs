//! The paper's Tables 2 and 4, for printing beside our figures.
//!
//! Values as printed (the paper's "RMS" is the RMS of the position signal, sheet §4.1); missing
//! % signs restored; `None` where the paper prints "—". Its known copy errors (13.125 % appears
//! three times, 11.446 % twice; sheet §4.4) are kept as printed.

/// One cell group of a table: RMS \[m\], overshoot \[%\], undershoot \[%\], rise time \[s\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperAxis {
    /// RMS of the signal \[m\].
    pub rms_m: f64,
    /// Overshoot \[%\].
    pub overshoot_pct: Option<f64>,
    /// Undershoot \[%\].
    pub undershoot_pct: Option<f64>,
    /// Rise time \[s\].
    pub rise_time_s: Option<f64>,
}

const fn a(rms_m: f64, os: f64, us: f64, rise: f64) -> PaperAxis {
    PaperAxis { rms_m, overshoot_pct: Some(os), undershoot_pct: Some(us), rise_time_s: Some(rise) }
}

/// Controllers in the tables' column order.
pub const COLUMNS: [&str; 6] = ["pid", "pid-sogp", "ibs", "ibs-sogp", "ibks", "ibks-sogp"];

/// Table 2 (5 m steps with the payload): `[axis][controller]`, axes X, Y, Z. The paper ran one
/// axis per simulation; each row is the run on that axis.
pub const TABLE_2: [[PaperAxis; 6]; 3] = [
    [
        a(3.383, 18.0, 1.999, 1.235),
        a(3.282, 0.526, 1.997, 1.873),
        a(3.342, 11.446, 3.365, 1.076),
        a(3.364, 13.125, 1.990, 1.455),
        a(3.326, 8.721, 1.993, 1.236),
        a(3.307, 8.824, 4.504, 1.283),
    ],
    [
        a(3.343, 13.636, 1.964, 1.212),
        a(3.317, 11.446, 2.188, 1.235),
        a(3.296, 12.963, 4.129, 0.982),
        a(3.317, 13.125, 1.970, 1.426),
        a(3.262, 4.605, 6.991, 1.152),
        a(3.100, 0.588, 2.792, 2.589),
    ],
    [
        a(2.981, 9.868, 8.161, 0.885),
        a(3.237, 0.519, 1.999, 1.115),
        PaperAxis { rms_m: 2.286, overshoot_pct: None, undershoot_pct: None, rise_time_s: None },
        a(3.199, 0.505, 1.999, 1.244),
        a(3.281, 0.503, 1.996, 1.250),
        a(3.285, 0.503, 1.997, 1.242),
    ],
];

/// Table 4 (spraying): `[axis][controller]`.
pub const TABLE_4: [[PaperAxis; 6]; 3] = [
    [
        a(3.524, 0.690, 2.203, 3.223),
        a(3.518, 0.217, 1.998, 3.218),
        a(3.510, 0.424, 1.999, 3.725),
        a(3.515, 13.125, 1.999, 2.982),
        a(3.444, 0.505, 1.999, 4.770),
        a(3.448, 0.487, 1.999, 4.919),
    ],
    [
        a(1.230, 5.851, 4.123, 2.659),
        a(1.229, 4.737, 4.630, 2.992),
        a(1.227, 6.989, 4.090, 3.866),
        a(1.226, 1.531, 2.000, 3.105),
        a(1.201, 1.531, 2.624, 4.769),
        a(1.199, 1.453, 2.625, 4.784),
    ],
    [
        a(4.872, 5.172, 11.545, 1.071),
        a(4.805, -1.322, 1.999, 1.185),
        a(3.668, 5.936, 1.981, 1.483),
        a(4.769, -0.877, 1.998, 1.301),
        a(4.829, 0.473, 1.997, 1.249),
        a(4.830, -0.073, 2.000, 1.267),
    ],
];

/// The paper's figures for `scenario` (a name like "payload-step-x"), axis 0..3 and controller.
pub fn lookup(scenario: &str, axis: usize, controller: &str) -> Option<PaperAxis> {
    let col = COLUMNS.iter().position(|c| *c == controller)?;
    let table = match scenario {
        "payload-step-x" if axis == 0 => &TABLE_2,
        "payload-step-y" if axis == 1 => &TABLE_2,
        "payload-step-z" if axis == 2 => &TABLE_2,
        "spraying" => &TABLE_4,
        _ => return None,
    };
    table.get(axis)?.get(col).copied()
}
