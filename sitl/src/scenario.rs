//! The paper's experiments (Section 5), as reconstructed by the sheet (§4.2, §4.3).
//!
//! - `step-x`, `step-y`, `step-z`: a 5 m pulse on one axis (altitude for z), commanded on
//!   `[1, 8)` s (held 7 s) and back to 0, run to 16 s, no payload. The timing is reconstructed
//!   from the paper's RMS ≈ 3.3 (`5 √(7/16) = 3.307`).
//! - `payload-step-*`: the same with the 10 kg payload on the 0.5 m cable, hanging at rest at the
//!   start, with the vehicle at its no-payload trim (the controllers do not know the payload).
//! - `spraying`: an altitude step to 5 m at t = 0; X/Y waypoints (0,0) until 10 s, (5,0) from
//!   10 s, (5,2) from 24 s and (0,2) from 30 s, end at 40 s: one 2 m lane change of a
//!   boustrophedon with 5 m legs, which is what the paper's Y RMS ≈ 1.2 allows (only about 36 % of
//!   the run at y = 2). X/Y waypoint steps pass through a critically damped 2nd-order prefilter
//!   (ω_n = 1.2 rad/s, 10–90 % ≈ 2.8 s; the paper's "smoothed commands"). The tank empties at
//!   0.15 kg/s (≈ 9 L/min, a typical agricultural nozzle set) from t = 10 s, when spraying starts
//!   on the first lane, down to a 1 kg residual: 10 kg → 5.5 kg over the run. The paper gives no
//!   rate; this one makes the mass change large enough to matter within the run.

use crate::metrics::StepWindow;

/// Names of the scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioName {
    /// 5 m pulse on North, no payload.
    StepX,
    /// 5 m pulse on East, no payload.
    StepY,
    /// 5 m pulse on altitude, no payload.
    StepZ,
    /// 5 m pulse on North with the 10 kg payload.
    PayloadStepX,
    /// 5 m pulse on East with the 10 kg payload.
    PayloadStepY,
    /// 5 m pulse on altitude with the 10 kg payload.
    PayloadStepZ,
    /// Boustrophedon lane change with a tank that empties.
    Spraying,
}

/// Amplitude of the step scenarios \[m\].
pub const STEP_M: f64 = 5.0;
/// Step scenarios: command on at this time \[s\].
pub const STEP_ON_S: f64 = 1.0;
/// Step scenarios: command off at this time \[s\] (held 7 s).
pub const STEP_OFF_S: f64 = 8.0;
/// Step scenarios: run length \[s\].
pub const STEP_RUN_S: f64 = 16.0;
/// The paper's payload \[kg\] and cable \[m\].
pub const PAYLOAD_KG: f64 = 10.0;
/// Cable length \[m\].
pub const CABLE_M: f64 = 0.5;
/// Spraying: run length \[s\].
pub const SPRAY_RUN_S: f64 = 40.0;
/// Spraying: flow \[kg/s\] and when it starts \[s\], and the tank's residual mass \[kg\].
pub const SPRAY_FLOW_KG_S: f64 = 0.15;
/// Spraying starts on the first lane.
pub const SPRAY_START_S: f64 = 10.0;
/// The tank never empties below this (tank + residual).
pub const SPRAY_RESIDUAL_KG: f64 = 1.0;
/// Spraying: prefilter natural frequency on X/Y \[rad/s\] (critically damped).
pub const SPRAY_PREFILTER_WN: f64 = 1.2;
/// Spraying: altitude \[m\].
pub const SPRAY_ALT_M: f64 = 5.0;
/// Spraying: X/Y waypoints `(t_from_s, north_m, east_m)`.
pub const SPRAY_WAYPOINTS: [(f64, f64, f64); 4] =
    [(0.0, 0.0, 0.0), (10.0, 5.0, 0.0), (24.0, 5.0, 2.0), (30.0, 0.0, 2.0)];

impl ScenarioName {
    /// All, in `list` order.
    pub const ALL: [ScenarioName; 7] = [
        ScenarioName::StepX,
        ScenarioName::StepY,
        ScenarioName::StepZ,
        ScenarioName::PayloadStepX,
        ScenarioName::PayloadStepY,
        ScenarioName::PayloadStepZ,
        ScenarioName::Spraying,
    ];

    /// Name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ScenarioName::StepX => "step-x",
            ScenarioName::StepY => "step-y",
            ScenarioName::StepZ => "step-z",
            ScenarioName::PayloadStepX => "payload-step-x",
            ScenarioName::PayloadStepY => "payload-step-y",
            ScenarioName::PayloadStepZ => "payload-step-z",
            ScenarioName::Spraying => "spraying",
        }
    }

    /// One line for `list`.
    pub fn description(self) -> &'static str {
        match self {
            ScenarioName::StepX => {
                "5 m pulse on North x, held 7 s (1-8 s of 16 s), no payload (paper Fig. 8)"
            }
            ScenarioName::StepY => "5 m pulse on East y, held 7 s, no payload (paper Fig. 8)",
            ScenarioName::StepZ => "5 m pulse on altitude, held 7 s, no payload (paper Fig. 8)",
            ScenarioName::PayloadStepX => {
                "5 m pulse on x with a 10 kg payload on a 0.5 m cable (paper Fig. 9, Table 2)"
            }
            ScenarioName::PayloadStepY => "5 m pulse on y with the 10 kg payload (paper Fig. 9, Table 2)",
            ScenarioName::PayloadStepZ => {
                "5 m pulse on altitude with the 10 kg payload (paper Fig. 9, Table 2)"
            }
            ScenarioName::Spraying => {
                "5 m altitude, 5 m lane, 2 m lane change, smoothed; tank 10 kg emptying at 0.15 kg/s (paper 5.3, Table 4)"
            }
        }
    }

    /// The payload at the start \[kg\] (0: none).
    pub fn payload_kg(self) -> f64 {
        match self {
            ScenarioName::StepX | ScenarioName::StepY | ScenarioName::StepZ => 0.0,
            _ => PAYLOAD_KG,
        }
    }

    /// Run length \[s\].
    pub fn duration_s(self) -> f64 {
        if self == ScenarioName::Spraying { SPRAY_RUN_S } else { STEP_RUN_S }
    }

    /// The axis a step scenario moves (0 x, 1 y, 2 altitude).
    fn step_axis(self) -> Option<usize> {
        match self {
            ScenarioName::StepX | ScenarioName::PayloadStepX => Some(0),
            ScenarioName::StepY | ScenarioName::PayloadStepY => Some(1),
            ScenarioName::StepZ | ScenarioName::PayloadStepZ => Some(2),
            ScenarioName::Spraying => None,
        }
    }

    /// True if X/Y waypoints pass through the prefilter.
    pub fn smoothed(self) -> bool {
        self == ScenarioName::Spraying
    }

    /// The raw commanded waypoint at `t` \[m, NED\].
    pub fn waypoint_ned_m(self, t_s: f64) -> [f64; 3] {
        match self.step_axis() {
            Some(axis) => {
                let mut p = [0.0; 3];
                if (STEP_ON_S..STEP_OFF_S).contains(&t_s) {
                    p[axis] = if axis == 2 { -STEP_M } else { STEP_M };
                }
                p
            }
            None => {
                let (_, n, e) = SPRAY_WAYPOINTS
                    .iter()
                    .rev()
                    .find(|(t0, _, _)| t_s >= *t0)
                    .copied()
                    .unwrap_or((0.0, 0.0, 0.0));
                [n, e, -SPRAY_ALT_M]
            }
        }
    }

    /// The sprayer at `t`: the spraying scenario switches it on at [`SPRAY_START_S`] on its
    /// own timer (the paper's case), where serve mode follows the autopilot's output.
    pub fn spray_on(self, t_s: f64) -> bool {
        self == ScenarioName::Spraying && t_s >= SPRAY_START_S
    }

    /// Spray flow at `t` \[kg/s\]: the plant's one sprayer input, as serve mode drives it.
    pub fn flow_kg_s(self, t_s: f64) -> f64 {
        crate::plant::spray_flow_kg_s(self.spray_on(t_s), SPRAY_FLOW_KG_S)
    }

    /// The metric window of each axis (x, y, altitude), in the metric's units (altitude up).
    pub fn windows(self) -> [Option<StepWindow>; 3] {
        let mut w = [None; 3];
        match self.step_axis() {
            Some(axis) => {
                w[axis] =
                    Some(StepWindow { t_on_s: STEP_ON_S, t_off_s: STEP_OFF_S, y0: 0.0, target: STEP_M });
            }
            None => {
                w[0] = Some(StepWindow { t_on_s: 10.0, t_off_s: 30.0, y0: 0.0, target: 5.0 });
                w[1] = Some(StepWindow { t_on_s: 24.0, t_off_s: SPRAY_RUN_S, y0: 0.0, target: 2.0 });
                w[2] = Some(StepWindow { t_on_s: 0.0, t_off_s: SPRAY_RUN_S, y0: 0.0, target: SPRAY_ALT_M });
            }
        }
        w
    }
}

/// A critically damped 2nd-order prefilter `ω_n²/(s + ω_n)²` on one axis, giving position,
/// velocity and acceleration (the feed-forward of the setpoint). Integrated exactly for a
/// piecewise-constant input (the waypoint changes only at control steps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prefilter {
    wn: f64,
    x: f64,
    v: f64,
}

impl Prefilter {
    /// At rest at `x0`.
    pub fn new(wn_rad_s: f64, x0: f64) -> Self {
        Self { wn: wn_rad_s, x: x0, v: 0.0 }
    }

    /// Advance by `h` toward `target`; returns (position, velocity, acceleration) at the end.
    pub fn step(&mut self, target: f64, h_s: f64) -> (f64, f64, f64) {
        // e(t) = x - target obeys ë + 2ω ė + ω² e = 0: e(t) = (A + B t) e^{-ω t}.
        let w = self.wn;
        let e0 = self.x - target;
        let a = e0;
        let b = self.v + w * e0;
        let decay = (-w * h_s).exp();
        let e = (a + b * h_s) * decay;
        let v = (b - w * (a + b * h_s)) * decay;
        self.x = target + e;
        self.v = v;
        (self.x, self.v, -2.0 * w * v - w * w * e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_scenarios_hold_the_pulse_for_seven_seconds() {
        let s = ScenarioName::PayloadStepZ;
        assert_eq!(s.waypoint_ned_m(0.99), [0.0; 3]);
        assert_eq!(s.waypoint_ned_m(1.0), [0.0, 0.0, -STEP_M]);
        assert_eq!(s.waypoint_ned_m(7.99), [0.0, 0.0, -STEP_M]);
        assert_eq!(s.waypoint_ned_m(8.0), [0.0; 3]);
        assert_eq!(ScenarioName::StepX.payload_kg(), 0.0);
        assert_eq!(s.payload_kg(), PAYLOAD_KG);
    }

    #[test]
    fn spraying_follows_the_lane_pattern_and_empties_the_tank_from_ten_seconds() {
        let s = ScenarioName::Spraying;
        assert_eq!(s.waypoint_ned_m(5.0), [0.0, 0.0, -5.0]);
        assert_eq!(s.waypoint_ned_m(12.0), [5.0, 0.0, -5.0]);
        assert_eq!(s.waypoint_ned_m(25.0), [5.0, 2.0, -5.0]);
        assert_eq!(s.waypoint_ned_m(39.0), [0.0, 2.0, -5.0]);
        assert_eq!(s.flow_kg_s(9.99), 0.0);
        assert_eq!(s.flow_kg_s(10.0), SPRAY_FLOW_KG_S);
    }

    #[test]
    fn prefilter_matches_the_critically_damped_step_response() {
        // x(t) = 1 - (1 + ω t) e^{-ω t} for a unit step from rest.
        let mut f = Prefilter::new(SPRAY_PREFILTER_WN, 0.0);
        let h = 0.01;
        let mut t = 0.0;
        let mut max_x: f64 = 0.0;
        for _ in 0..1000 {
            let (x, v, a) = f.step(1.0, h);
            t += h;
            let w = SPRAY_PREFILTER_WN;
            let exact = 1.0 - (1.0 + w * t) * (-w * t).exp();
            assert!((x - exact).abs() < 1e-9, "t {t}: {x} vs {exact}");
            assert!((v - w * w * t * (-w * t).exp()).abs() < 1e-9);
            assert!((a - w * w * (1.0 - w * t) * (-w * t).exp()).abs() < 1e-9);
            max_x = max_x.max(x);
        }
        assert!(max_x <= 1.0, "critically damped: no overshoot");
    }
}
