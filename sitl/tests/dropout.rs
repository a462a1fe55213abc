//! Plant-level check that a sensor dropout costs the flight almost nothing: the core flies a
//! lost sample on the model's prediction instead of skipping the period (which held the
//! motors and stopped every filter's clock for it: a 5 m step with 20 % dropout then pitched
//! to ±14° against ±5° commanded, and the last 2 s kept 3-4° of attitude peak to peak).
//!
//! The expectation is physical: one lost sample in five at 100 Hz leaves the loop four
//! fifths of its measurements at the same rate, which the attitude and position loops
//! (bandwidths of a few rad/s) cannot tell from the full set; the prediction is the model the
//! incremental laws close on, so the flight must stay within a small fraction of its own
//! motion of the flight without dropout.

use plumb_firmware::Controller;
use plumb_firmware::params::ParamId;
use plumb_sitl::runner::{RunSpec, run};
use plumb_sitl::scenario::ScenarioName;
use plumb_sitl::sensors::SensorConfig;

struct Compared {
    /// Largest pointwise roll/pitch difference between the two flights \[deg\].
    worst_att_diff_deg: f64,
    clean_tilt_deg: f64,
    clean_peak_swing_deg: f64,
    lossy_peak_swing_deg: f64,
    lossy_residual_swing_deg: f64,
    lossy_att_pp_deg: f64,
    clean_att_pp_deg: f64,
}

/// The flights with and without 20 % dropout, same seed.
fn compare(controller: Controller, delay_steps: usize, payload_kg: f64, cable_m: f64) -> Compared {
    let fly = |dropout_prob: f64| {
        let mut spec = RunSpec::new(ScenarioName::PayloadStepX, controller);
        spec.set_payload_kg(payload_kg);
        spec.plant.cable_m = cable_m;
        spec.params.push((ParamId::PLB_SW_L, cable_m as f32));
        spec.sensors = SensorConfig { delay_steps, dropout_prob, ..SensorConfig::default() };
        spec.seed = 1;
        run(&spec).expect("run")
    };
    let clean = fly(0.0);
    let lossy = fly(0.2);
    let worst = clean
        .rows
        .iter()
        .zip(&lossy.rows)
        .flat_map(|(a, b)| (0..2).map(move |i| (a.euler_rad[i] - b.euler_rad[i]).abs()))
        .fold(0.0_f64, f64::max)
        .to_degrees();
    Compared {
        worst_att_diff_deg: worst,
        clean_tilt_deg: clean.summary.tilt_max_deg,
        clean_peak_swing_deg: clean.summary.swing.peak_deg,
        lossy_peak_swing_deg: lossy.summary.swing.peak_deg,
        lossy_residual_swing_deg: lossy.summary.swing.residual_deg,
        lossy_att_pp_deg: lossy.summary.attitude_pp_last2s_deg,
        clean_att_pp_deg: clean.summary.attitude_pp_last2s_deg,
    }
}

#[test]
fn twenty_percent_dropout_leaves_the_flight_as_it_was() {
    // Stated bounds: at every step the attitude stays within 12.5 % of the largest tilt of
    // the flight without dropout (worst measured: 10.5 %, IBKS, 30 ms delay, 5 kg on 1.5 m); the peak swing within 10 % of that flight's; the attitude peak
    // to peak over the last 2 s within 0.25° of that flight's. (Holding the motors and
    // skipping the period instead missed all three: ±14° of pitch against ±5°, 3-4° p-p.
    // Every filter must see the period pass: the cable-length estimator skipping the lost
    // periods alone put the 10 kg flight 11.6° away from the one without dropout.)
    for controller in [Controller::Pid, Controller::Ibs, Controller::Ibks, Controller::IbksSogp] {
        for (delay, payload_kg, cable_m) in [(0, 0.0, 0.5), (3, 0.0, 0.5), (0, 10.0, 0.5), (3, 5.0, 1.5)] {
            let c = compare(controller, delay, payload_kg, cable_m);
            println!(
                "{:9} delay {delay}, {payload_kg:4.1} kg on {cable_m} m: attitude within {:.2}° of the flight without dropout (its tilt {:.1}°); peak swing {:.1}° against {:.1}°, residual {:.2}°, last 2 s p-p {:.2}° against {:.2}°",
                controller.name(),
                c.worst_att_diff_deg,
                c.clean_tilt_deg,
                c.lossy_peak_swing_deg,
                c.clean_peak_swing_deg,
                c.lossy_residual_swing_deg,
                c.lossy_att_pp_deg,
                c.clean_att_pp_deg,
            );
            let what = format!("{controller:?} delay {delay} {payload_kg} kg");
            assert!(c.worst_att_diff_deg <= 0.125 * c.clean_tilt_deg, "{what}");
            assert!(
                (c.lossy_peak_swing_deg - c.clean_peak_swing_deg).abs() <= 0.1 * c.clean_peak_swing_deg,
                "{what}"
            );
            assert!((c.lossy_att_pp_deg - c.clean_att_pp_deg).abs() <= 0.25, "{what}");
        }
    }
}
