//! The plant case shared by `plant.rs` (criterion) and `plant_icount.rs` (callgrind).

use plumb_firmware::timing::PERIOD_US;
use plumb_sitl::plant::{Plant, PlantInputs, PlantParams};
use plumb_sitl::runner::PLANT_SUBSTEPS;
use plumb_sitl::scenario::PAYLOAD_KG;

/// The plant step length \[s\]: the runner's RK4 at 1 kHz.
pub const H_S: f64 = PERIOD_US as f64 / 1e6 / PLANT_SUBSTEPS as f64;

/// The paper's vehicle with the 10 kg payload, in hover at its no-payload trim (so the payload
/// swings and the cable works), and the inputs that hold that trim.
pub fn hover_plant() -> (Plant, PlantInputs) {
    let params = PlantParams { payload_kg: PAYLOAD_KG, ..PlantParams::default() };
    let state = Plant::hover_state(&params, false);
    let u = PlantInputs::from_rotor_speeds(&params, &state.rotor_omega_rad_s);
    let plant = Plant::new(params, state).expect("the default plant is valid");
    (plant, u)
}
