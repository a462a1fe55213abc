//! Mission files: the parsers against hand-written files in QGC's documented formats
//! (`tests/data/`), `mission check` through the real binary, and serve mode refusing a bad file
//! before it starts.

use std::path::PathBuf;
use std::process::Command;

use plumb_firmware::Params;
use plumb_firmware::nav::{MissionItem, NavConfig};
use plumb_mavlink::{Autopilot, Home};
use plumb_sitl::mission_file::{Format, LoadError, estimate, load_into, parse};

/// PX4's default home, as serve mode uses it.
const HOME: (f64, f64, f32) = (47.397742, 8.545594, 488.0);
/// Metres per degree of latitude on the sphere the files were written with (R = 6371 km); the
/// vehicle projects on its own, so positions agree within [`POS_TOL_M`].
const M_PER_DEG: f64 = 6_371_000.0 * std::f64::consts::PI / 180.0;
const POS_TOL_M: f32 = 0.1;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

fn read(name: &str) -> String {
    std::fs::read_to_string(data(name)).expect("test file")
}

fn vehicle() -> Box<Autopilot<8>> {
    Box::new(Autopilot::new(Params::new(), 1, Home::from_degrees(HOME.0, HOME.1, HOME.2)))
}

fn sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_plumb-sitl")).args(args).output().expect("binary runs")
}

fn ne(item: &MissionItem) -> Option<(f32, f32, f32)> {
    match item {
        MissionItem::Waypoint { pos_ned_m: p, .. } => Some((p.x, p.y, -p.z)),
        _ => None,
    }
}

#[test]
fn a_qgc_survey_plan_flattens_its_transects_and_maps_the_sprayer() {
    let (format, m) = parse(&read("spray_survey.plan")).expect("parses");
    assert_eq!(format, Format::Plan);
    // 4 simple items before the survey, the survey's 6 pre-computed items, 3 after.
    let commands: Vec<u16> = m.mission.iter().map(|r| r.command).collect();
    assert_eq!(commands, [22, 178, 16, 183, 16, 206, 16, 16, 16, 206, 183, 16, 20]);
    assert_eq!(m.mission.iter().map(|r| r.seq).collect::<Vec<_>>(), (0..13).collect::<Vec<u16>>());
    assert!(m.fence.is_empty() && m.rally.is_empty());
    assert_eq!(m.file_home, Some((HOME.0, HOME.1, 488.0)));
    // Positions in degE7 for the global frame (QGC's params[4..6] are degrees).
    assert_eq!(m.mission[0].x, 473_977_420);
    assert_eq!(m.mission[0].frame, 3);

    let mut ap = vehicle();
    assert_eq!(load_into(&mut ap, &m), Ok(()));
    let items = ap.navigator().mission().items();
    assert_eq!(items[0], MissionItem::Takeoff { alt_m: 5.0 });
    assert_eq!(items[1], MissionItem::ChangeSpeed { speed_m_s: 3.0 });
    assert_eq!(items[3], MissionItem::Spray { on: true }, "DO_SET_SERVO 9 at 1900 us");
    assert_eq!(items[10], MissionItem::Spray { on: false }, "DO_SET_SERVO 9 at 1100 us");
    assert_eq!(items[5], MissionItem::Ignored, "camera trigger distance");
    // The survey's corners, as written (north, east, altitude above home).
    for (i, want) in
        [(4, (10.0, 0.0, 5.0)), (6, (30.0, 0.0, 5.0)), (7, (30.0, 6.0, 5.0)), (8, (10.0, 6.0, 5.0))]
    {
        let got = ne(&items[i]).expect("a waypoint");
        assert!(
            (got.0 - want.0).abs() < POS_TOL_M
                && (got.1 - want.1).abs() < POS_TOL_M
                && (got.2 - want.2).abs() < 1e-4,
            "item {i}: {got:?}, want {want:?}"
        );
    }
}

#[test]
fn the_plan_geofence_and_rally_points_become_fence_and_rally_items() {
    let (_, m) = parse(&read("spray_survey_fence.plan")).expect("parses");
    assert_eq!(m.mission.len(), 13);
    // One inclusion polygon of 4 vertices (5001, param1 = 4), one exclusion circle (5004).
    let fence: Vec<(u16, f32, u8)> =
        m.fence.iter().map(|r| (r.command, r.params[0], r.mission_type)).collect();
    assert_eq!(fence, [(5001, 4.0, 1), (5001, 4.0, 1), (5001, 4.0, 1), (5001, 4.0, 1), (5004, 5.0, 1)]);
    // The circle's centre (20 m north, 20 m east of home).
    let c = m.fence[4];
    let north_m = (f64::from(c.x - 473_977_420) * 1e-7) * M_PER_DEG;
    assert!((north_m - 20.0).abs() < 0.05, "{north_m}");
    // The rally point, 10 m above home.
    assert_eq!(m.rally.len(), 1);
    assert_eq!(
        (m.rally[0].command, m.rally[0].frame, m.rally[0].z, m.rally[0].mission_type),
        (5100, 3, 10.0, 2)
    );
    // The vehicle takes them as uploads of mission types 1 and 2: one polygon, one circle, one
    // rally point 20 m... (the file's), and the mission inside the fence.
    let mut ap = vehicle();
    assert_eq!(load_into(&mut ap, &m), Ok(()));
    assert_eq!(ap.navigator().fence().shapes().len(), 2);
    assert_eq!(ap.navigator().rally_points().points().len(), 1);
    // A fence that leaves out the survey refuses the mission, naming the first item outside.
    let mut small = m.clone();
    for (raw, (dn, de)) in
        small.fence.iter_mut().take(4).zip([(-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0)])
    {
        raw.x = 473_977_420 + (dn / M_PER_DEG * 1e7) as i32;
        raw.y = 85_455_940 + (de / (M_PER_DEG * (47.397742f64).to_radians().cos()) * 1e7) as i32;
    }
    small.fence.truncate(4);
    match load_into(&mut vehicle(), &small) {
        Err(LoadError::Item(r)) => assert_eq!(r.error, plumb_mavlink::MissionError::Denied, "{r:?}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_plan_do_jump_targets_the_item_with_that_do_jump_id() {
    // QGC numbers items by doJumpId from 1; the jump's param1 is that id.
    let plan = r#"{"fileType": "Plan", "version": 1, "mission": {"items": [
        {"type": "SimpleItem", "command": 22, "frame": 3, "doJumpId": 1, "params": [0,0,0,null,47.397742,8.545594,4]},
        {"type": "SimpleItem", "command": 16, "frame": 3, "doJumpId": 2, "params": [0,0,0,null,47.39783,8.545594,4]},
        {"type": "SimpleItem", "command": 16, "frame": 3, "doJumpId": 3, "params": [0,0,0,null,47.39783,8.54566,4]},
        {"type": "SimpleItem", "command": 177, "frame": 2, "doJumpId": 4, "params": [2,3,0,0,0,0,0]},
        {"type": "SimpleItem", "command": 177, "frame": 2, "doJumpId": 5, "params": [42,1,0,0,0,0,0]}
    ]}}"#;
    let (_, m) = parse(plan).expect("parses");
    assert_eq!(m.mission[3].params[0], 1.0, "doJumpId 2 is index 1");
    assert_eq!(m.mission[3].params[1], 3.0);
    // An unknown id points past the end: the vehicle refuses it as it refuses any bad target.
    let mut ap = vehicle();
    match load_into(&mut ap, &m) {
        Err(LoadError::Item(r)) => {
            assert_eq!((r.seq, r.command), (4, 177));
            assert_eq!(r.text().text.as_str(), "Item 4 DO_JUMP: jump target not in mission");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_wpl_110_file_skips_the_ardupilot_home_and_shifts_its_jumps() {
    let (format, m) = parse(&read("spray_jump.waypoints")).expect("parses");
    assert_eq!(format, Format::Wpl110);
    assert_eq!(m.file_home, Some((HOME.0, HOME.1, 488.0)));
    let commands: Vec<u16> = m.mission.iter().map(|r| r.command).collect();
    assert_eq!(commands, [22, 16, 187, 16, 16, 187, 177, 21]);
    let mut ap = vehicle();
    assert_eq!(load_into(&mut ap, &m), Ok(()));
    let items = ap.navigator().mission().items();
    assert_eq!(items[2], MissionItem::Spray { on: true }, "DO_SET_ACTUATOR set 1 = 1");
    assert_eq!(items[5], MissionItem::Spray { on: false }, "DO_SET_ACTUATOR set 1 = -1");
    // File index 4 (the waypoint 20 m north) is mission index 3.
    assert_eq!(items[6], MissionItem::Jump { target: 3, repeat: 1 });
    let got = ne(&items[3]).expect("waypoint");
    assert!((got.0 - 20.0).abs() < POS_TOL_M && got.1.abs() < POS_TOL_M, "{got:?}");
}

#[test]
fn malformed_files_are_refused_with_the_line_or_field_at_fault() {
    for (text, needle) in [
        ("hello", "not a mission file"),
        ("QGC WPL 120\n", "expected \"QGC WPL 110\""),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3\t8.5\t488\n", "line 2: 11 fields"),
        ("QGC WPL 110\n1\t0\t3\t16\t0\t0\t0\t0\t47.3\t8.5\t5\t1\n", "line 2: INDEX 1, expected 0"),
        ("QGC WPL 110\n0\t0\t3\t16\tx\t0\t0\t0\t47.3\t8.5\t5\t1\n", "field 5 \"x\""),
        ("{\"fileType\": \"Mission\"}", "\"fileType\" is not \"Plan\""),
        (
            "{\"fileType\": \"Plan\", \"mission\": {\"items\": [{\"type\": \"SimpleItem\", \"command\": 16, \"frame\": 3, \"params\": [0,0,0]}]}}",
            "mission.items[0]: \"params\" has 3 values",
        ),
        (
            "{\"fileType\": \"Plan\", \"mission\": {\"items\": [{\"type\": \"ComplexItem\", \"complexItemType\": \"StructureScan\"}]}}",
            "ComplexItem \"StructureScan\" has no TransectStyleComplexItem.Items",
        ),
        ("{\"fileType\": \"Plan\", \"mission\": ", "not valid JSON"),
    ] {
        match parse(text) {
            Err(e) => assert!(e.contains(needle), "{e:?} lacks {needle:?}"),
            Ok(m) => panic!("{text:?} parsed: {m:?}"),
        }
    }
}

#[test]
fn the_estimate_counts_jumps_holds_and_the_sprayed_legs() {
    let cfg = NavConfig::from_params(&Params::new());
    let wp = |n: f32, e: f32| MissionItem::Waypoint {
        pos_ned_m: nalgebra::Vector3::new(n, e, -5.0),
        hold_s: 0.0,
        accept_radius_m: None,
        yaw_rad: None,
    };
    // Takeoff 5 m, 10 m dry, 10 m sprayed, then a jump flies the last two legs once more, dry
    // for the first of them (the spray is switched off after the sprayed leg).
    let items = [
        MissionItem::Takeoff { alt_m: 5.0 },
        wp(10.0, 0.0),
        MissionItem::Spray { on: true },
        wp(20.0, 0.0),
        MissionItem::Spray { on: false },
        wp(20.0, 10.0),
        MissionItem::Jump { target: 1, repeat: 1 },
    ];
    let e = estimate(&items, &cfg);
    let v = f64::from(cfg.xy_cruise_m_s);
    let up = f64::from(cfg.z_up_auto_m_s);
    // Path: 5 up, then 10 + 10 + 10, then back to (10,0) ≈ 14.14, 10, 10.
    let back = 200f64.sqrt();
    let path = 5.0 + 30.0 + back + 20.0;
    assert!((e.path_m - path).abs() < 1e-3, "{e:?}");
    assert!((e.time_s - (5.0 / up + (30.0 + back + 20.0) / v)).abs() < 1e-3, "{e:?}");
    // Sprayed: the 10 m leg, twice (the jump flies it again, switched on again by item 2).
    assert!((e.spray_path_m - 20.0).abs() < 1e-3, "{e:?}");
    assert!((e.spray_time_s - 20.0 / v).abs() < 1e-3, "{e:?}");
}

#[test]
fn mission_check_prints_each_item_and_the_totals() {
    let file = data("spray_survey.plan");
    let out = sitl(&["mission", "check", file.to_str().unwrap(), "--home", "47.397742,8.545594,488"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    // A header, 13 items, the totals and the file's home.
    assert_eq!(lines.len(), 1 + 13 + 2, "{text}");
    assert!(lines[1].contains("NAV_TAKEOFF") && lines[1].trim_end().ends_with("off"), "{}", lines[1]);
    assert!(lines[4].contains("DO_SET_SERVO") && lines[4].trim_end().ends_with("on"), "{}", lines[4]);
    let corner: Vec<&str> = lines[7].split_whitespace().collect();
    assert_eq!(corner[1], "NAV_WAYPOINT");
    let n: Vec<f32> = corner[2..5].iter().map(|v| v.parse().unwrap()).collect();
    assert_eq!(n, [30.0, 0.0, 5.0], "{}", lines[7]);
    assert!(lines[11].contains("DO_SET_SERVO") && lines[11].trim_end().ends_with("off"), "{}", lines[11]);
    assert!(lines[6].contains("DO_SET_CAM_TRIGG_DIST") && lines[6].contains("ignored"), "{}", lines[6]);
    // Sprayed: (8,-4)→(10,0) ≈ 4.47 m, then 20 + 6 + 20 m of survey.
    let totals = lines[14];
    assert!(totals.starts_with("13 items; path "), "{totals}");
    assert!(totals.contains("(50.5 m and"), "{totals}");
}

#[test]
fn mission_check_names_the_refused_item_and_exits_non_zero() {
    let dir = std::env::temp_dir().join(format!("plumb-missions-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A WPL whose second item drives servo 5, not the sprayer's 9 (PLB_SPRAY_SERVO).
    let bad = dir.join("bad.waypoints");
    std::fs::write(
        &bad,
        "QGC WPL 110\n0\t0\t3\t22\t0\t0\t0\t0\t47.397742\t8.545594\t5\t1\n1\t0\t2\t183\t5\t1900\t0\t0\t0\t0\t0\t1\n",
    )
    .unwrap();
    let out = sitl(&["mission", "check", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("item 1 DO_SET_SERVO refused: not PLB_SPRAY_SERVO (MISSION_ACK 6)"), "{err}");
    assert!(out.stdout.is_empty(), "prints nothing it would fly");
    // The same file is fine once servo 5 is the sprayer.
    let out = sitl(&["mission", "check", bad.to_str().unwrap(), "--param", "PLB_SPRAY_SERVO=5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // A mission 137 km from home (issue 12): the reason says so.
    let far = dir.join("far.waypoints");
    std::fs::write(&far, "QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\t48.63\t8.545594\t5\t1\n").unwrap();
    let out = sitl(&["mission", "check", far.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("item 0 NAV_WAYPOINT refused: latitude too far from home"), "{err}");
    // Bad arguments: exit 2, before reading anything.
    let out = sitl(&["mission", "check", bad.to_str().unwrap(), "--home", "95,8,488"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("latitude must be within ±90°"));
    let out = sitl(&["mission", "check", dir.join("missing.plan").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    // Serve mode refuses it in one line before its banner or binding a port.
    let out = sitl(&["--mission", bad.to_str().unwrap(), "--instance", "7", "--duration", "1"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--mission: item 1 DO_SET_SERVO refused: not PLB_SPRAY_SERVO"), "{err}");
    assert!(out.stdout.is_empty(), "{}", String::from_utf8_lossy(&out.stdout));
    let _ = std::fs::remove_dir_all(&dir);
}
