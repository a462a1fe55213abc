//! The simulated flight battery: a LiPo pack drained by the rotors' electrical power, with an
//! open-circuit voltage curve over the state of charge and a sag through its internal resistance.
//! The board reports what a power module with coulomb counting measures
//! ([`plumb_hal::BatteryStatus`]: terminal voltage, current, remaining fraction, charge used).
//!
//! **Power.** Each rotor's thrust `f = k_f ω²` (the plant's rotor speeds) needs the ideal power
//! of momentum theory, `f · v_i` with the induced velocity `v_i = √(f / (2 ρ A))`, so
//! `P_ideal = f^{3/2} / √(2 ρ A)` (Leishman, *Principles of Helicopter Aerodynamics*, 2nd ed.,
//! eq. 2.14–2.20); the shaft needs `P_ideal / FM` and the pack `P_shaft / η`. Transients (the
//! power to spin a rotor up) and forward-flight induced-power savings are left out.
//!
//! | Constant | Value | Where it comes from |
//! |---|---|---|
//! | rotor diameter | 0.762 m (30 in) | the size ~25–30 kg quadrotors fly; the plant's rotors sit 2d = 1.26 m apart, so 30 in props clear each other |
//! | air density ρ | 1.225 kg/m³ | ISA sea level |
//! | figure of merit FM | 0.70 | typical of small well-designed rotors (0.6–0.75, Leishman §2.9) |
//! | motor + ESC efficiency η | 0.85 | typical brushless outrunner with its ESC near hover load |
//! | avionics | 30 W | flight controller, GNSS, radios, payload sensor |
//! | pack | 12S LiPo, 22 000 mAh | a common heavy-lift pack (e.g. Tattu 12S 22 Ah); 46.8 V at storage charge as before |
//! | internal resistance | 30 mΩ | 12 cells × 2.5 mΩ, a fresh 22 Ah 25C cell; not scaled by `--battery-mah` |
//! | open-circuit voltage | [`OCV_PER_CELL`] | the resting-voltage chart for LiPo cells published by pack makers and RC guides, 4.20 V full to 3.27 V empty |
//!
//! Hover of the 17 kg vehicle with its 10 kg payload: 66.2 N per rotor, `v_i` = 7.7 m/s,
//! 510 W ideal, 856 W from the pack per rotor, ≈ 3.45 kW in all: ≈ 78 A at 44 V, and a full
//! 22 Ah pack lasts ≈ 16.6 min (the `hover_endurance` test flies it).
//!
//! **Pack.** The terminal voltage is `V = n · V_oc(soc) − I R`; the current for a power demand
//! `P` solves `P = (n V_oc − I R) I`, the smaller root. Past the pack's maximum power
//! (`(n V_oc)² / 4R`) it delivers that maximum (the load is starved). The state of charge falls
//! by `∫ I dt / C` and stops at 0 (the model has no brown-out: the motors keep their commands).

use plumb_hal::BatteryStatus;

/// Open-circuit (resting) voltage of one LiPo cell at 0 %, 5 %, …, 100 % charge \[V\].
pub const OCV_PER_CELL: [f64; 21] = [
    3.27, 3.61, 3.69, 3.71, 3.73, 3.75, 3.77, 3.79, 3.80, 3.82, 3.84, 3.85, 3.87, 3.91, 3.95, 3.98, 4.02,
    4.08, 4.11, 4.15, 4.20,
];

/// Rotor disc radius \[m\] (30-inch propellers).
pub const ROTOR_RADIUS_M: f64 = 0.381;
/// Air density \[kg/m³\] (ISA sea level).
pub const AIR_DENSITY_KG_M3: f64 = 1.225;
/// Rotor figure of merit (ideal over actual hover power).
pub const FIGURE_OF_MERIT: f64 = 0.70;
/// Motor and ESC efficiency (shaft over electrical power).
pub const MOTOR_EFFICIENCY: f64 = 0.85;
/// Avionics draw \[W\].
pub const AVIONICS_W: f64 = 30.0;
/// Default pack capacity \[mAh\].
pub const DEFAULT_CAPACITY_MAH: f64 = 22_000.0;
/// Default cell count (12S).
pub const DEFAULT_CELLS: u32 = 12;
/// Default internal resistance of the pack \[Ω\].
pub const DEFAULT_RESISTANCE_OHM: f64 = 0.030;
/// Capacities `--battery-mah` accepts \[mAh\].
pub const CAPACITY_RANGE_MAH: (f64, f64) = (100.0, 200_000.0);

/// The pack's fixed figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryParams {
    /// Capacity \[mAh\].
    pub capacity_mah: f64,
    /// Cells in series.
    pub cells: u32,
    /// Internal resistance of the pack \[Ω\].
    pub resistance_ohm: f64,
}

impl Default for BatteryParams {
    fn default() -> Self {
        Self {
            capacity_mah: DEFAULT_CAPACITY_MAH,
            cells: DEFAULT_CELLS,
            resistance_ohm: DEFAULT_RESISTANCE_OHM,
        }
    }
}

/// Open-circuit voltage of one cell at state of charge `soc` (clamped to \[0, 1\]), linear
/// between the chart's points \[V\].
pub fn ocv_per_cell(soc: f64) -> f64 {
    let x = soc.clamp(0.0, 1.0) * (OCV_PER_CELL.len() - 1) as f64;
    let i = (x.floor() as usize).min(OCV_PER_CELL.len() - 2);
    let f = x - i as f64;
    OCV_PER_CELL[i] + f * (OCV_PER_CELL[i + 1] - OCV_PER_CELL[i])
}

/// Electrical power the rotors need for thrusts `thrust_n` \[N\], plus the avionics \[W\].
pub fn electrical_power_w(thrust_n: &[f64]) -> f64 {
    let area = core::f64::consts::PI * ROTOR_RADIUS_M * ROTOR_RADIUS_M;
    let k = 1.0 / (2.0 * AIR_DENSITY_KG_M3 * area).sqrt();
    let ideal: f64 = thrust_n.iter().map(|f| f.max(0.0).powf(1.5) * k).sum();
    ideal / (FIGURE_OF_MERIT * MOTOR_EFFICIENCY) + AVIONICS_W
}

/// The pack's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    /// Fixed figures.
    pub params: BatteryParams,
    soc: f64,
    consumed_ah: f64,
    current_a: f64,
    voltage_v: f64,
}

impl Battery {
    /// A pack at state of charge `soc` (clamped to \[0, 1\]), at rest.
    pub fn new(params: BatteryParams, soc: f64) -> Self {
        let soc = soc.clamp(0.0, 1.0);
        let mut b = Self { params, soc, consumed_ah: 0.0, current_a: 0.0, voltage_v: 0.0 };
        b.voltage_v = b.open_circuit_v();
        b
    }

    /// State of charge in \[0, 1\].
    pub fn soc(&self) -> f64 {
        self.soc
    }

    /// Open-circuit voltage of the pack now \[V\].
    pub fn open_circuit_v(&self) -> f64 {
        f64::from(self.params.cells) * ocv_per_cell(self.soc)
    }

    /// Terminal voltage of the last step \[V\].
    pub fn voltage_v(&self) -> f64 {
        self.voltage_v
    }

    /// Current of the last step \[A\].
    pub fn current_a(&self) -> f64 {
        self.current_a
    }

    /// Supply `power_w` \[W\] for `h_s` \[s\]: the current and the sagged voltage, then the charge.
    pub fn step(&mut self, power_w: f64, h_s: f64) {
        let v_oc = self.open_circuit_v();
        let r = self.params.resistance_ohm;
        let p = power_w.max(0.0);
        let i = if r <= 0.0 {
            p / v_oc
        } else {
            let disc = v_oc * v_oc - 4.0 * r * p;
            // Beyond the maximum power point the pack gives what it can: I = V_oc / 2R.
            if disc > 0.0 { (v_oc - disc.sqrt()) / (2.0 * r) } else { v_oc / (2.0 * r) }
        };
        self.current_a = i;
        self.voltage_v = v_oc - i * r;
        let ah = i * h_s / 3600.0;
        self.consumed_ah += ah;
        self.soc = (self.soc - ah / (self.params.capacity_mah / 1000.0)).max(0.0);
    }

    /// What the board's power monitor reports.
    pub fn status(&self) -> BatteryStatus {
        BatteryStatus {
            voltage_v: self.voltage_v as f32,
            current_a: Some(self.current_a as f32),
            remaining: Some(self.soc as f32),
            consumed_ah: Some(self.consumed_ah as f32),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Plant, PlantParams};

    const H_S: f64 = 0.01;

    /// ∫₀¹ V_oc(s) ds of the pack \[V\], by a fine midpoint sum over the chart.
    fn mean_ocv(cells: u32) -> f64 {
        let n = 100_000;
        (0..n).map(|k| ocv_per_cell((k as f64 + 0.5) / n as f64)).sum::<f64>() / n as f64 * f64::from(cells)
    }

    /// Drain at constant power until empty: (time \[s\], ∫I dt \[A h\], ∫V I dt \[W h\], ∫I²R dt \[W h\]).
    fn drain(params: BatteryParams, power_w: f64) -> (f64, f64, f64, f64) {
        let mut b = Battery::new(params, 1.0);
        let (mut t, mut q, mut e, mut loss) = (0.0, 0.0, 0.0, 0.0);
        while b.soc() > 0.0 && t < 1e6 {
            b.step(power_w, H_S);
            t += H_S;
            q += b.current_a() * H_S / 3600.0;
            e += b.voltage_v() * b.current_a() * H_S / 3600.0;
            loss += b.current_a().powi(2) * params.resistance_ohm * H_S / 3600.0;
        }
        (t, q, e, loss)
    }

    #[test]
    fn the_charge_drawn_to_empty_is_the_capacity_and_the_energy_its_integral_of_voltage() {
        // Without resistance the terminal energy is the chemical energy C · mean(V_oc).
        let ideal = BatteryParams { resistance_ohm: 0.0, ..BatteryParams::default() };
        let (t, q, e, _) = drain(ideal, 3000.0);
        let c_ah = ideal.capacity_mah / 1000.0;
        assert!((q - c_ah).abs() / c_ah < 1e-3, "charge {q} A h");
        let chem_wh = c_ah * mean_ocv(ideal.cells);
        assert!((e - chem_wh).abs() / chem_wh < 2e-3, "energy {e} W h vs {chem_wh}");
        assert!((3000.0 * t / 3600.0 - e).abs() / e < 1e-3);
        // With resistance the same charge delivers less: the chemical energy minus ∫I²R dt.
        let real = BatteryParams::default();
        let (t_r, q_r, e_r, loss) = drain(real, 3000.0);
        assert!((q_r - c_ah).abs() / c_ah < 1e-3);
        assert!(t_r < t && loss > 0.0);
        assert!((e_r + loss - chem_wh).abs() / chem_wh < 3e-3, "{e_r} + {loss} vs {chem_wh}");
    }

    #[test]
    fn voltage_sags_below_the_resting_voltage_by_i_r() {
        let mut b = Battery::new(BatteryParams::default(), 0.5);
        let rest = b.open_circuit_v();
        assert!((rest - 12.0 * 3.84).abs() < 1e-9, "{rest}");
        b.step(0.0, H_S);
        assert_eq!(b.voltage_v(), rest);
        let mut prev = rest;
        for p in [500.0, 2000.0, 4000.0] {
            let mut c = Battery::new(BatteryParams::default(), 0.5);
            c.step(p, H_S);
            assert!(c.voltage_v() < prev, "{p} W: {} V", c.voltage_v());
            assert!((rest - c.voltage_v() - c.current_a() * 0.030).abs() < 1e-9);
            assert!((c.voltage_v() * c.current_a() - p).abs() < 1e-6);
            prev = c.voltage_v();
        }
    }

    #[test]
    fn hover_endurance_of_the_default_pack_with_the_nominal_payload_is_15_to_25_min() {
        let params = PlantParams::default();
        let hover = Plant::hover_state(&params, true);
        let thrust: Vec<f64> = hover.rotor_omega_rad_s.iter().map(|w| params.k_f * w * w).collect();
        let total: f64 = thrust.iter().sum();
        let weight = (params.mass_vehicle_kg + params.payload_kg) * params.gravity_m_s2;
        assert!((total - weight).abs() / weight < 1e-6, "{total} N vs {weight} N");
        let p = electrical_power_w(&thrust);
        let (t, ..) = drain(BatteryParams::default(), p);
        println!("hover: {p:.0} W, endurance {:.1} min", t / 60.0);
        assert!((15.0..=25.0).contains(&(t / 60.0)), "{} min", t / 60.0);
    }

    #[test]
    fn power_grows_as_thrust_to_the_three_halves() {
        let p1 = electrical_power_w(&[50.0]) - AVIONICS_W;
        let p2 = electrical_power_w(&[200.0]) - AVIONICS_W;
        assert!((p2 / p1 - 8.0).abs() < 1e-9);
        assert_eq!(electrical_power_w(&[0.0, -1.0]), AVIONICS_W);
    }
}
