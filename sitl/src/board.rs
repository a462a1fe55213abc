//! The simulated board: the `plumb-hal` traits implemented over the plant, as a Cortex-M board
//! implements them over its drivers. The runner talks to the core only through these.

use plumb_hal::{
    BatteryStatus, BoardStatus, ErrorKind, GpsFix, GpsStatus, Instant, MotorCommands, Motors, NavSample,
    NavSource, PayloadSample, PayloadSensor, SensorHealth, StatusSource,
};

use crate::battery::{Battery, electrical_power_w};
use crate::ground::Ground;
use crate::plant::{Plant, PlantInputs};
use crate::sensors::Sensors;

/// What the simulated vehicle's avionics report besides navigation, at first: fixed figures a
/// scenario may change (a 12S pack at storage voltage, full; a good 3D fix; every sensor
/// healthy). With a [`Battery`] on the board (serve mode), the battery figures are its own.
pub const SIM_STATUS: BoardStatus = BoardStatus {
    battery: Some(BatteryStatus {
        voltage_v: 46.8,
        current_a: None,
        remaining: Some(1.0),
        consumed_ah: None,
    }),
    gps: Some(GpsStatus { fix: GpsFix::Fix3d, satellites: 14, hdop: Some(0.7), vdop: Some(1.0) }),
    health: Some(SensorHealth::ALL_OK),
};

/// The plant with its sensors and the motor inputs currently applied.
#[derive(Debug, Clone)]
pub struct SimBoard {
    /// The physics.
    pub plant: Plant,
    /// The sensor model.
    pub sensors: Sensors,
    /// Inputs held on the plant until the next motor write (zero-order hold).
    pub inputs: PlantInputs,
    /// The ground, if the vehicle can touch it (serve mode); the paper's experiments have none.
    pub ground: Option<Ground>,
    /// The vehicle rested on the ground after the last plant step.
    pub on_ground: bool,
    /// Battery, GPS receiver and health ([`SIM_STATUS`] at first).
    pub status: BoardStatus,
    /// The flight battery, drained by the rotors (`None`: the fixed figures of `status`).
    pub battery: Option<Battery>,
    now: Instant,
}

impl SimBoard {
    /// A board whose motors hold the plant's current rotor speeds.
    pub fn new(plant: Plant, sensors: Sensors) -> Self {
        let w_max = plant.params.omega_max_rad_s;
        let inputs = PlantInputs {
            speed_cmd: plant.state.rotor_omega_rad_s.map(|w| w / w_max),
            ..PlantInputs::default()
        };
        Self {
            plant,
            sensors,
            inputs,
            ground: None,
            on_ground: false,
            status: SIM_STATUS,
            battery: None,
            now: Instant::default(),
        }
    }

    /// Set the simulated time the next sample is taken at.
    pub fn set_time(&mut self, now: Instant) {
        self.now = now;
    }

    /// Put `battery` on the board: its figures replace the fixed ones.
    pub fn with_battery(mut self, battery: Battery) -> Self {
        self.status.battery = Some(battery.status());
        self.battery = Some(battery);
        self
    }

    /// Integrate the plant for `steps` steps of `h_s` with the held inputs (and drain the
    /// battery by the rotors' power at each step).
    pub fn advance(&mut self, steps: u32, h_s: f64) {
        for _ in 0..steps {
            self.plant.step(&self.inputs, h_s);
            if let Some(g) = self.ground {
                self.on_ground = g.constrain(&mut self.plant);
            }
            if let Some(b) = self.battery.as_mut() {
                let k_f = self.plant.params.k_f;
                let thrust_n = self.plant.state.rotor_omega_rad_s.map(|w| k_f * w * w);
                b.step(electrical_power_w(&thrust_n), h_s);
            }
        }
        if let Some(b) = &self.battery {
            self.status.battery = Some(b.status());
        }
    }
}

impl NavSource for SimBoard {
    type Error = ErrorKind;

    fn read(&mut self) -> Result<NavSample, ErrorKind> {
        Ok(self.sensors.sample(&self.plant, &self.inputs, self.now, self.on_ground))
    }
}

impl Motors for SimBoard {
    type Error = ErrorKind;

    fn write(&mut self, cmd: &MotorCommands) -> Result<(), ErrorKind> {
        if cmd.speed.iter().all(|s| s.is_finite()) {
            self.inputs.speed_cmd = cmd.speed.map(f64::from);
            Ok(())
        } else {
            // The plant keeps the previous command; the caller learns why.
            Err(ErrorKind::OutOfRange)
        }
    }
}

impl PayloadSensor for SimBoard {
    type Error = ErrorKind;

    /// The cable-angle encoder and load cell, ideal.
    fn read(&mut self) -> Result<PayloadSample, ErrorKind> {
        let (alpha, beta) = self.plant.swing_angles();
        let s = &self.plant.state;
        Ok(PayloadSample {
            t_valid: self.now,
            swing_alpha_rad: alpha as f32,
            swing_beta_rad: beta as f32,
            mass_kg: if s.payload_attached { s.payload_kg as f32 } else { 0.0 },
        })
    }
}

impl StatusSource for SimBoard {
    type Error = ErrorKind;

    fn status(&mut self) -> Result<BoardStatus, ErrorKind> {
        Ok(self.status)
    }
}
