//! The paper's experiments, end to end through the runner: what must hold for every
//! configuration, the SOGP's effect with the payload, determinism and the golden trajectory.

use plumb_firmware::Controller;
use plumb_sitl::runner::{RunSpec, Summary, run};
use plumb_sitl::scenario::ScenarioName;
use plumb_sitl::sensors::SensorConfig;

fn summary(s: ScenarioName, c: Controller) -> Summary {
    run(&RunSpec::new(s, c)).expect("run starts").summary
}

/// The paper's ±30° per-axis tilt limit.
const TILT_LIMIT_DEG: f64 = 30.0;

#[test]
fn every_controller_completes_every_scenario_with_the_tilt_limit_held_and_finite_values() {
    for s in ScenarioName::ALL {
        for c in Controller::ALL {
            let r = summary(s, c);
            let what = format!("{} / {}", s.name(), c.name());
            assert!(r.all_finite, "{what}: non-finite value");
            assert!(
                r.roll_pitch_max_deg <= TILT_LIMIT_DEG,
                "{what}: roll/pitch reached {}°",
                r.roll_pitch_max_deg
            );
            assert_eq!(r.slack_steps, 0, "{what}: the cable went slack");
            assert!((r.sim_time_s - s.duration_s()).abs() < 1e-9);
            if c.sogp() {
                let g = r.sogp.expect("SOGP summary");
                assert!(g.updates > 0 && g.resets == 0, "{what}: {g:?}");
                assert!(g.basis_vectors.iter().all(|&b| usize::from(b) <= g.budget));
            } else {
                assert!(r.sogp.is_none());
            }
        }
    }
}

fn iae(r: &Summary, axes: &[usize]) -> f64 {
    axes.iter().map(|&i| [&r.axes.x, &r.axes.y, &r.axes.z][i].iae_m_s).sum()
}

/// The paper's claim with the paper's laws: the SOGP lowers PID's and IBS's tracking error with
/// the unknown payload (mostly on Z, the weight). PID's hover-thrust estimate (`PLB_PID_HTE`,
/// off here) takes the weight out of the base PID too; with it on (the default) the claim left
/// is the issue's: no SOGP configuration more than 2 % worse than its base in total, and lower
/// on X–Y than its base on the spraying run.
#[test]
fn sogp_lowers_the_tracking_error_of_pid_and_ibs_with_the_payload_and_does_not_hurt_ibks() {
    use plumb_firmware::params::ParamId;
    for (s, axes) in [(ScenarioName::PayloadStepZ, &[2][..]), (ScenarioName::Spraying, &[0, 1, 2][..])] {
        let e = |c, hte: f32| {
            let mut spec = RunSpec::new(s, c);
            spec.params.push((ParamId::PLB_PID_HTE, hte));
            iae(&run(&spec).expect("run starts").summary, axes)
        };
        let (pid, pid_gp) = (e(Controller::Pid, 0.0), e(Controller::PidSogp, 0.0));
        let (ibs, ibs_gp) = (e(Controller::Ibs, 0.0), e(Controller::IbsSogp, 0.0));
        let (ibks, ibks_gp) = (e(Controller::Ibks, 0.0), e(Controller::IbksSogp, 0.0));
        assert!(pid_gp < pid, "{}: pid-sogp {pid_gp} vs pid {pid}", s.name());
        assert!(ibs_gp < ibs, "{}: ibs-sogp {ibs_gp} vs ibs {ibs}", s.name());
        assert!(ibks_gp <= 1.02 * ibks, "{}: ibks-sogp {ibks_gp} vs ibks {ibks}", s.name());
        let (pid, pid_gp) = (e(Controller::Pid, 1.0), e(Controller::PidSogp, 1.0));
        assert!(pid_gp <= 1.02 * pid, "{} (HTE): pid-sogp {pid_gp} vs pid {pid}", s.name());
    }
    let xy = |c| iae(&summary(ScenarioName::Spraying, c), &[0, 1]);
    for (base, gp) in [
        (Controller::Pid, Controller::PidSogp),
        (Controller::Ibs, Controller::IbsSogp),
        (Controller::Ibks, Controller::IbksSogp),
    ] {
        let (b, g) = (xy(base), xy(gp));
        assert!(g <= b, "spraying X-Y: {gp:?} {g} vs {base:?} {b}");
    }
}

/// PID's hover-thrust estimate (`PLB_PID_HTE`) against the heaviest payload of the ranges: 15 kg
/// under the 17 kg the cascade assumes, on 1 m, the altitude step. Table 1's gains alone have a
/// closed-loop pole at −0.124 1/s (firmware `pid` docs) and end the run more than 0.2 m off the
/// altitude; with the mass ratio estimated (32/17) the vertical loop has its design gain and
/// ends within 0.2 m, and the sag when the payload is picked up is under half the law's own.
#[test]
fn pid_holds_its_altitude_under_a_heavy_unknown_payload_with_the_hover_thrust_estimate() {
    use plumb_firmware::params::ParamId;
    let fly = |hte: f32| {
        let mut spec = RunSpec::new(ScenarioName::PayloadStepZ, Controller::Pid);
        spec.set_payload_kg(15.0);
        spec.plant.cable_m = 1.0;
        spec.params.push((ParamId::PLB_SW_L, 1.0));
        spec.params.push((ParamId::PLB_PID_HTE, hte));
        let out = run(&spec).unwrap();
        let sag = out.rows.iter().filter(|r| r.t_s < 1.0).map(|r| r.pos_ned_m[2]).fold(0.0, f64::max);
        (out.summary.final_pos_error_m.vertical, sag)
    };
    let (paper_end, paper_sag) = fly(0.0);
    let (end, sag) = fly(1.0);
    assert!(paper_end > 0.2, "the paper's P-PID ends {paper_end} m off");
    assert!(end <= 0.2, "with the estimate: {end} m off");
    assert!(sag < 0.5 * paper_sag, "sag {sag} m vs {paper_sag} m");
}

#[test]
fn ibs_without_the_payload_model_sags_by_the_predicted_bias() {
    // Sheet §2.5: (m_L/m̂) g / (1 + k_p k_s) below the 5 m target, k_p = 1.5, k_s = 3.
    let out = run(&RunSpec::new(ScenarioName::PayloadStepZ, Controller::Ibs)).unwrap();
    let at_off = out.rows.iter().rfind(|r| r.t_s < 8.0).expect("rows");
    let expected = (10.0 / 17.0) * 9.80665 / (1.0 + 1.5 * 3.0);
    let sag = 5.0 - (-at_off.pos_ned_m[2]);
    assert!((sag - expected).abs() < 0.05, "sag {sag} m, expected {expected} m");
}

#[test]
fn same_seed_gives_a_bit_identical_log_and_another_seed_does_not() {
    let spec = |seed| RunSpec {
        seed,
        sensors: SensorConfig::realistic(),
        duration_s: Some(4.0),
        ..RunSpec::new(ScenarioName::PayloadStepX, Controller::IbksSogp)
    };
    let a = run(&spec(3)).unwrap().rows;
    let b = run(&spec(3)).unwrap().rows;
    let c = run(&spec(4)).unwrap().rows;
    let text = |rows: &[plumb_sitl::log::Row]| rows.iter().map(|r| r.csv_line()).collect::<Vec<_>>();
    assert_eq!(text(&a), text(&b));
    assert_ne!(text(&a), text(&c));
}

/// A short run whose CSV is committed: any change in behaviour shows as a diff. Regenerate on
/// purpose with `PLUMB_BLESS=1 cargo test -p plumb-sitl --test scenarios golden`.
#[test]
fn golden_trajectory_payload_step_x_ibks_sogp() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/payload-step-x_ibks-sogp_3s.csv");
    let spec =
        RunSpec { duration_s: Some(3.0), ..RunSpec::new(ScenarioName::PayloadStepX, Controller::IbksSogp) };
    let rows = run(&spec).unwrap().rows;
    // Every 10th step (0.1 s) keeps the file small; the full state is in each row.
    let mut text = plumb_sitl::log::csv_header();
    text.push('\n');
    for r in rows.iter().step_by(10) {
        text.push_str(&r.csv_line());
        text.push('\n');
    }
    if std::env::var_os("PLUMB_BLESS").is_some() {
        std::fs::write(path, &text).expect("write golden");
    }
    let golden = std::fs::read_to_string(path).expect("golden file (bless with PLUMB_BLESS=1)");
    if golden != text {
        let first = golden.lines().zip(text.lines()).position(|(a, b)| a != b);
        panic!("trajectory changed from the golden file (first differing line: {first:?}); bless on purpose");
    }
}

/// IBS holds its point in steady wind through the steady-force feed-forward (`PLB_SW_STEADY_FF`):
/// 2 kg on 1 m in 8 m/s from 45°, ideal sensors, the altitude step. Without it the paper's law
/// (and no swing damping) settles where its stiffness balances the drag: the vehicle's and the payload's (0.2 + 0.05
/// kg/m · 64 m²/s² on 17 + 2 kg, 0.84 m/s²) over 1 + k_p k_s = 3 (PLB_IBS_KP_XY 1,
/// PLB_IBS_KS_XY 2), 0.28 m off its point. With it, under half that: the steady residual it
/// feeds forward is a 5 s low-pass learned while the reference holds, still settling at the end
/// of the 20 s scenario.
#[test]
fn ibs_holds_its_point_in_steady_wind_with_the_steady_force_fed_forward() {
    use plumb_firmware::params::ParamId;
    let spec = |controller, ff: f32| {
        let mut spec = RunSpec::new(ScenarioName::PayloadStepZ, controller);
        spec.set_payload_kg(2.0);
        spec.plant.cable_m = 1.0;
        spec.params.push((ParamId::PLB_SW_L, 1.0));
        spec.params.push((ParamId::PLB_SW_STEADY_FF, ff));
        spec.wind = plumb_sitl::wind::WindConfig::from_speed_dir(8.0, 45.0, 0.0);
        spec
    };
    for controller in [Controller::Ibs, Controller::IbsSogp] {
        let off = run(&spec(controller, 1.0)).unwrap().summary.final_pos_error_m.horizontal;
        assert!(off <= 0.14, "{controller:?}: {off} m off its point");
    }
    let expected = (0.25 * 64.0 / 19.0) / (1.0 + 1.0 * 2.0);
    // The paper's law alone: no feed-forward, no swing damping.
    let mut paper = spec(Controller::Ibs, 0.0);
    paper.params.push((ParamId::PLB_SW_DAMP, 0.0));
    let off = run(&paper).unwrap().summary.final_pos_error_m.horizontal;
    assert!((off - expected).abs() < 0.2 * expected, "the paper's IBS: {off} m, expected {expected} m");
}

/// IBKS holds its point against a payload hanging off the vertical in steady wind: its
/// increment cancels any steady force, the cable's steady pull included (only the swinging part
/// is left to the damper). 15 kg on 0.3 m in 8 m/s from 45°, ideal sensors, the altitude step
/// (no horizontal command): the payload's drag (0.05 kg/m · 64 m²/s² = 3.2 N) pulls the vehicle
/// 0.19 m/s² sideways; with that pull left in the residual IBKS ended 0.18–0.22 m off its point
/// (the ranges sweep; 0.02–0.06 m now).
#[test]
fn ibks_cancels_the_steady_pull_of_a_payload_hanging_in_wind() {
    for controller in [Controller::Ibks, Controller::IbksSogp] {
        let mut spec = RunSpec::new(ScenarioName::PayloadStepZ, controller);
        spec.set_payload_kg(15.0);
        spec.plant.cable_m = 0.3;
        spec.params.push((plumb_firmware::params::ParamId::PLB_SW_L, 0.3));
        spec.wind = plumb_sitl::wind::WindConfig::from_speed_dir(8.0, 45.0, 0.0);
        let s = run(&spec).unwrap().summary;
        assert!(
            s.final_pos_error_m.horizontal <= 0.1,
            "{controller:?}: {} m off its point",
            s.final_pos_error_m.horizontal
        );
    }
}

/// The same after a shaped move: 10 kg on 1 m in 8 m/s from 45°, ideal sensors, the 5 m step
/// on North and back. The steady angle is learned while the reference pendulum is at rest; the
/// shaped move leaves it ringing at ~0.9°, and with its angle and rate each held below 0.01 it
/// counted as moving through the whole hold: the steady pull went unlearned and IBKS ended
/// 0.16 m off its point (firmware `swing::REF_AT_REST`, an amplitude now).
#[test]
fn ibks_cancels_the_steady_pull_in_wind_after_a_shaped_move() {
    for controller in [Controller::Ibks, Controller::IbksSogp] {
        let mut spec = RunSpec::new(ScenarioName::PayloadStepX, controller);
        spec.plant.cable_m = 1.0;
        spec.params.push((plumb_firmware::params::ParamId::PLB_SW_L, 1.0));
        spec.wind = plumb_sitl::wind::WindConfig::from_speed_dir(8.0, 45.0, 0.0);
        let off = run(&spec).unwrap().summary.final_pos_error_m.horizontal;
        assert!(off <= 0.1, "{controller:?}: {off} m off its point");
    }
}

/// A light payload on a long cable with realistic sensors and the cable setting 50 % long: the
/// spraying run with 2 kg on 1.5 m (`PLB_SW_L` 2.25), the tank emptying to its 1 kg residual.
/// The measured cable angle is then mostly accelerometer noise (0.09 rad per sample for 1 kg),
/// which plain least squares read as a short pendulum: with that estimate the shaper and the
/// damper flew the wrong pendulum and this run ended with 3.5° (PID) and 5.6° (IBKS) swinging
/// over its last 2 s (the limit: 3°; 1.2° each with the estimator off). With the
/// estimate compensated for the noise (firmware `swing::CableEstimator`) the swing is under the
/// limit and the length flown lies between the cable and the setting: it came out within a
/// fifth of the cable while the noise's share weighed 3 in the estimate's trust; at 10 (the
/// hold-out grid's 1 kg payloads, `CABLE_NOISE_DISTRUST`), the tank's last 1 kg is mostly noise
/// and the blend leans back toward the setting (1.97 m PID, 1.90 m IBKS; 1.3° / 1.2° of swing).
/// What must not come back is the short runaway.
#[test]
fn a_light_payload_on_a_long_cable_is_not_left_swinging_through_the_cable_estimate() {
    // The cable flown and the setting 50 % long [m].
    let (cable_m, setting_m) = (1.5, 2.25);
    for controller in [Controller::Pid, Controller::Ibks] {
        let mut spec = RunSpec {
            seed: 4,
            sensors: SensorConfig::realistic(),
            ..RunSpec::new(ScenarioName::Spraying, controller)
        };
        spec.set_payload_kg(2.0);
        spec.plant.cable_m = cable_m;
        spec.params.push((plumb_firmware::params::ParamId::PLB_SW_L, setting_m as f32));
        let out = run(&spec).unwrap();
        let l = out.rows.last().unwrap().swing_cable_m;
        let residual = out.summary.swing.residual_deg;
        println!("{controller:?}: cable flown {l:.2} m ({cable_m} m), residual swing {residual:.2}°");
        assert!(l > 0.8 * cable_m && l <= setting_m, "{controller:?}: cable flown {l} m");
        assert!(residual < 3.0, "{controller:?}: {residual}° of residual swing");
    }
}

/// With realistic sensors the bare vehicle holds its altitude with every law, IBKS included.
/// The attitude increment differences the gyro (0.005 rad/s of noise: 0.7 rad/s² per sample):
/// fed back unfiltered, that jittered the motor commands by 0.14 of full speed, and the
/// motors' lag and square law turned the jitter into 6.6 % less thrust than commanded, which
/// the position IBKS, having no integrator, answered with a steady sag of 0.11 m (PID's
/// integrator hid it: 0.03 m). With the paired low-pass (`PLB_ATT_LPF_TAU`, 10 Hz) the sag is
/// what the position noise leaves; the limit is a quarter of the ranges' 0.2 m.
#[test]
fn with_realistic_sensors_ibks_holds_its_altitude_without_a_sag() {
    for controller in [Controller::Ibks, Controller::Pid] {
        let spec = RunSpec {
            seed: 11,
            sensors: SensorConfig::realistic(),
            ..RunSpec::new(ScenarioName::StepZ, controller)
        };
        let v = run(&spec).unwrap().summary.final_pos_error_m.vertical;
        let mut off = spec.clone();
        off.params.push((plumb_firmware::params::ParamId::PLB_ATT_LPF_TAU, 0.0));
        let v_off = run(&off).unwrap().summary.final_pos_error_m.vertical;
        println!("{controller:?}: altitude error {v:.3} m ({v_off:.3} m unfiltered)");
        assert!(v < 0.05, "{controller:?}: {v} m low");
        if controller == Controller::Ibks {
            assert!(v_off > 0.08, "unfiltered, the sag this test is about: {v_off} m");
        }
    }
}
