//! One row per control step of a run: what `--out DIR` writes as CSV and what the plots draw.

use serde::Serialize;

/// Signals of one 10 ms control step, all SI, world NED / body FRD (altitude is `-pos_ned_m[2]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Row {
    /// Simulated time \[s\].
    pub t_s: f64,
    /// Vehicle position \[m, NED\].
    pub pos_ned_m: [f64; 3],
    /// Vehicle velocity \[m/s, NED\].
    pub vel_ned_m_s: [f64; 3],
    /// Attitude \[roll, pitch, yaw\] (ZYX) \[rad\].
    pub euler_rad: [f64; 3],
    /// Body rate \[rad/s, FRD\].
    pub omega_frd_rad_s: [f64; 3],
    /// The scenario's raw commanded waypoint \[m, NED\] (what the metrics compare against).
    pub cmd_ned_m: [f64; 3],
    /// The setpoint handed to the core (smoothed where the scenario smooths) \[m, NED\].
    pub setpoint_ned_m: [f64; 3],
    /// Thrust command \[N\].
    pub thrust_cmd_n: f64,
    /// Filtered attitude command \[roll, pitch, yaw\] \[rad\].
    pub euler_cmd_rad: [f64; 3],
    /// Motor speed commands, fraction of ω_max.
    pub motor_cmd: [f64; 4],
    /// Rotor speeds \[rad/s\].
    pub rotor_rad_s: [f64; 4],
    /// Payload swing from the downward vertical, α (1.13) \[rad\].
    pub alpha_rad: f64,
    /// Payload swing azimuth from North, β (1.13) \[rad\].
    pub beta_rad: f64,
    /// Payload mass \[kg\] (0 once dropped or without payload).
    pub payload_kg: f64,
    /// Cable tension \[N\].
    pub tension_n: f64,
    /// GP residual correction subtracted from the specific-thrust command \[m/s², NED\].
    pub gp_corr_m_s2: [f64; 3],
    /// GP learned control effectiveness per axis (1 = nominal).
    pub gp_eff: [f64; 3],
    /// GP basis vectors in use per axis.
    pub gp_basis: [u16; 3],
    /// The swing observer's estimate of the cable direction's horizontal components q
    /// \[-, North, East\] (≈ swing angles; compare with the plant's α, β).
    pub swing_q: [f64; 2],
    /// The swing the shaped reference itself asks for, q_ref \[-, North, East\].
    pub swing_q_ref: [f64; 2],
    /// The swing-damping acceleration added to the command \[m/s², North, East\].
    pub swing_acc_m_s2: [f64; 2],
    /// The cable length the swing part flies with \[m\] (the setting or its online estimate).
    pub swing_cable_m: f64,
}

/// Column names of [`Row`] in CSV order.
pub fn csv_header() -> String {
    let mut cols: Vec<String> = vec!["t_s".into()];
    let v3 = |name: &str, axes: [&str; 3]| axes.map(|a| format!("{name}_{a}"));
    cols.extend(v3("pos", ["n_m", "e_m", "d_m"]));
    cols.extend(v3("vel", ["n_m_s", "e_m_s", "d_m_s"]));
    cols.extend(v3("att", ["roll_rad", "pitch_rad", "yaw_rad"]));
    cols.extend(v3("rate", ["p_rad_s", "q_rad_s", "r_rad_s"]));
    cols.extend(v3("cmd", ["n_m", "e_m", "d_m"]));
    cols.extend(v3("sp", ["n_m", "e_m", "d_m"]));
    cols.push("thrust_cmd_n".into());
    cols.extend(v3("att_cmd", ["roll_rad", "pitch_rad", "yaw_rad"]));
    cols.extend((1..=4).map(|i| format!("motor{i}_cmd")));
    cols.extend((1..=4).map(|i| format!("rotor{i}_rad_s")));
    cols.extend(["alpha_rad", "beta_rad", "payload_kg", "tension_n"].map(String::from));
    cols.extend(v3("gp_corr", ["n_m_s2", "e_m_s2", "d_m_s2"]));
    cols.extend(v3("gp_eff", ["n", "e", "d"]));
    cols.extend(v3("gp_basis", ["n", "e", "d"]));
    cols.extend(["swing_q_n", "swing_q_e", "swing_qref_n", "swing_qref_e"].map(String::from));
    cols.extend(["swing_acc_n_m_s2", "swing_acc_e_m_s2", "swing_cable_m"].map(String::from));
    cols.join(",")
}

impl Row {
    /// Every value of the row in [`csv_header`] order (the basis counts as floats).
    pub fn values(&self) -> Vec<f64> {
        let mut f = Vec::with_capacity(58);
        f.push(self.t_s);
        f.extend(self.pos_ned_m);
        f.extend(self.vel_ned_m_s);
        f.extend(self.euler_rad);
        f.extend(self.omega_frd_rad_s);
        f.extend(self.cmd_ned_m);
        f.extend(self.setpoint_ned_m);
        f.push(self.thrust_cmd_n);
        f.extend(self.euler_cmd_rad);
        f.extend(self.motor_cmd);
        f.extend(self.rotor_rad_s);
        f.extend([self.alpha_rad, self.beta_rad, self.payload_kg, self.tension_n]);
        f.extend(self.gp_corr_m_s2);
        f.extend(self.gp_eff);
        f.extend(self.gp_basis.map(f64::from));
        f.extend(self.swing_q);
        f.extend(self.swing_q_ref);
        f.extend(self.swing_acc_m_s2);
        f.push(self.swing_cable_m);
        f
    }

    /// The row as one CSV line (no newline), in [`csv_header`] order. Floats are written with
    /// Rust's shortest round-trip formatting, so equal values give equal text.
    pub fn csv_line(&self) -> String {
        self.values().iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")
    }
}

/// The CSV's metadata header: `#` lines (pandas `comment='#'`, numpy `comments='#'`) naming
/// the program, scenario, controller, seed and every parameter.
pub fn csv_metadata(meta: &crate::flightlog::LogMeta, params: &plumb_firmware::Params) -> String {
    use plumb_firmware::params::{PARAM_TABLE, ParamId};
    let mut text = format!(
        "# plumb-sitl {}\n# scenario: {}\n# controller: {}\n# seed: {}\n# units: SI, NED world frame, FRD body frame, radians\n",
        env!("CARGO_PKG_VERSION"),
        meta.scenario,
        meta.controller,
        meta.seed
    );
    let list: Vec<String> = ParamId::ALL
        .iter()
        .zip(PARAM_TABLE)
        .map(|(&id, i)| format!("{}={}", i.name, params.get(id)))
        .collect();
    text.push_str(&format!("# params: {}\n", list.join(" ")));
    text
}

/// `v` with `sig` significant digits, shortest form, and never `-0`.
pub fn fmt_sig(v: f64, sig: usize) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return v.to_string();
    }
    let digits = sig as i32 - 1 - v.abs().log10().floor() as i32;
    let text = if digits > 0 { format!("{:.*}", digits as usize, v) } else { format!("{v:.0}") };
    let text =
        if text.contains('.') { text.trim_end_matches('0').trim_end_matches('.').to_string() } else { text };
    if text == "-0" { "0".into() } else { text }
}

/// Significant digits of the CSV files: f32-level, far below the sensors' noise.
pub const CSV_SIGNIFICANT_DIGITS: usize = 7;

impl Row {
    /// The row as one CSV line with [`CSV_SIGNIFICANT_DIGITS`] (what `--out` writes; the golden
    /// trajectory keeps [`Row::csv_line`]'s exact round trip).
    pub fn csv_line_compact(&self) -> String {
        self.values().iter().map(|&v| fmt_sig(v, CSV_SIGNIFICANT_DIGITS)).collect::<Vec<_>>().join(",")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compact_values_keep_seven_digits_and_drop_negative_zero() {
        assert_eq!(fmt_sig(-0.0, 7), "0");
        assert_eq!(fmt_sig(-1e-12, 7), "-0.000000000001");
        assert_eq!(fmt_sig(0.1 + 0.2, 7), "0.3");
        assert_eq!(fmt_sig(123456789.0, 7), "123456789");
        assert_eq!(fmt_sig(-1.234567891, 7), "-1.234568");
        assert_eq!(fmt_sig(5.0, 7), "5");
    }

    #[test]
    fn header_and_line_have_the_same_number_of_columns() {
        let n = csv_header().split(',').count();
        assert_eq!(Row::default().csv_line().split(',').count(), n);
        assert_eq!(n, 1 + 6 * 3 + 1 + 3 + 8 + 4 + 3 * 3 + 3 * 2 + 1);
    }
}
