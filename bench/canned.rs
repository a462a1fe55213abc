//! The canned flight of the loop-timing benchmarks: a hover-to-step sequence flown in closed loop
//! by a small deterministic model, so that every configuration meets the same situations and the
//! SOGP sees novel inputs (a payload pull it has to learn, then steps on every axis).
//!
//! Shared, as a plain source file, by the host benchmarks (`firmware/benches/*`, through
//! `#[path]`) and the Cortex-M program (`bench/m4`): `no_std`, no allocation, f32 only, so that
//! it costs little on the M4 and never enters a measured region anyway (only
//! [`plumb_firmware::FlightCore::step`] is timed).
//!
//! The model is deliberately simpler than the SITL plant (which is f64 and `std`): a rigid body
//! with the core's own motor model (1.19) and mixer (1.21), and the 10 kg payload as a point mass
//! on a stiff, damped elastic cable of 0.5 m, integrated by semi-implicit Euler at 1 kHz. The
//! vehicle starts at its no-payload trim, as in the SITL's payload scenarios, so the core first
//! has to catch the payload's weight.
//!
//! Setpoint schedule (NED, raw steps, yaw 0), [`STEPS`] periods of 10 ms:
//! hover at the origin until 1 s; 3 m North at 1 s; 2 m up at 3 s; 2 m East at 5 s; back to the
//! origin at 7 s; end at 9 s.
//!
//! It also holds the SOGP worst case ([`full_sogp`]): a model whose budget is full and a sample
//! whose update adds it and deletes another basis vector.
#![allow(dead_code)] // Each user takes a subset.

use nalgebra::{UnitQuaternion, Vector3};
use plumb_firmware::actuator::MotorModel;
use plumb_firmware::gains::Gains;
use plumb_firmware::gp_obs::GP_INPUTS;
use plumb_firmware::math::{GRAVITY_M_S2, clamp, e3};
use plumb_firmware::mixer::Airframe;
use plumb_firmware::params::{ParamId, Params};
use plumb_firmware::pos_ibks::PosRef;
use plumb_firmware::sogp::{Sogp, SogpConfig, Update};
use plumb_firmware::timing::{DT_S, LOOP_RATE_HZ, PERIOD_US};
use plumb_firmware::{Controller, Inputs, Setpoint};
use plumb_hal::{Instant, MotorCommands, NavSample};

/// Periods of the canned flight (9 s at 100 Hz).
pub const STEPS: usize = 9 * LOOP_RATE_HZ as usize;
/// The first period after the hover, when the first setpoint step is commanded.
pub const FIRST_STEP_AT: usize = LOOP_RATE_HZ as usize;
/// Payload mass \[kg\] (the paper's).
pub const PAYLOAD_KG: f32 = 10.0;
/// Cable rest length \[m\].
pub const CABLE_M: f32 = 0.5;
/// Integration sub-steps per control period (1 kHz).
const SUBSTEPS: u32 = 10;
/// Cable axial natural frequency with the payload alone \[rad/s\] (10 Hz).
const CABLE_WN_RAD_S: f32 = 2.0 * core::f32::consts::PI * 10.0;
/// Cable damping \[N s/m\].
const CABLE_DAMPING_N_S_M: f32 = 500.0;
/// Linear air drag of the vehicle and of the payload \[N s/m\].
const DRAG_N_S_M: f32 = 0.5;

/// `(from period, north, east, down)` of the setpoint schedule \[m, NED\].
const SCHEDULE: [(usize, f32, f32, f32); 5] = [
    (0, 0.0, 0.0, 0.0),
    (100, 3.0, 0.0, 0.0),
    (300, 3.0, 0.0, -2.0),
    (500, 3.0, 2.0, -2.0),
    (700, 0.0, 0.0, 0.0),
];

/// The parameters of one configuration (everything else at its default).
pub fn params(c: Controller) -> Params {
    let mut p = Params::new();
    // PLB_CTRL takes the integers 0..=5, which `param_value` gives: this cannot be refused.
    let _ = p.set(ParamId::PLB_CTRL, c.param_value());
    p
}

/// The setpoint of period `k`.
pub fn setpoint(k: usize) -> Setpoint {
    let mut p = Vector3::zeros();
    for &(from, n, e, d) in SCHEDULE.iter() {
        if k >= from {
            p = Vector3::new(n, e, d);
        }
    }
    Setpoint { pos: PosRef { pos_ned_m: p, ..Default::default() }, yaw_rad: 0.0 }
}

/// The time of period `k`.
pub fn time(k: usize) -> Instant {
    Instant::from_micros(k as u64 * PERIOD_US)
}

/// State of the canned-flight model.
#[derive(Debug, Clone)]
pub struct CannedFlight {
    airframe: Airframe,
    mass_kg: f32,
    inertia_kg_m2: Vector3<f32>,
    motor_tau_s: f32,
    motors: MotorModel,
    pos_ned_m: Vector3<f32>,
    vel_ned_m_s: Vector3<f32>,
    q_frd_to_ned: UnitQuaternion<f32>,
    omega_frd_rad_s: Vector3<f32>,
    accel_frd_m_s2: Vector3<f32>,
    load_pos_ned_m: Vector3<f32>,
    load_vel_ned_m_s: Vector3<f32>,
    /// A ground plane at z = 0 (the whole-tick flight starts on it); `false` for the hover start.
    ground: bool,
    k: usize,
}

impl CannedFlight {
    /// Level hover at the origin, payload hanging at rest, rotors at the no-payload hover speed
    /// (what [`plumb_firmware::FlightCore::arm_in_hover`] assumes). The vehicle is the one the
    /// core's gains describe (m̂, Ĵ, airframe, motor lag): only the payload is unknown to it.
    pub fn new(g: &Gains) -> Self {
        let a = g.airframe;
        let hover_f = g.mass_kg * GRAVITY_M_S2 / 4.0;
        let speed = clamp(libm::sqrtf(hover_f / a.k_f) / a.omega_max_rad_s(), 0.0, 1.0);
        let mut motors = MotorModel::new();
        motors.set_all(speed, &a);
        let stretch = GRAVITY_M_S2 / (CABLE_WN_RAD_S * CABLE_WN_RAD_S);
        Self {
            airframe: a,
            mass_kg: g.mass_kg,
            inertia_kg_m2: g.att.inertia_kg_m2,
            motor_tau_s: g.motor_tau_s,
            motors,
            pos_ned_m: Vector3::zeros(),
            vel_ned_m_s: Vector3::zeros(),
            q_frd_to_ned: UnitQuaternion::identity(),
            omega_frd_rad_s: Vector3::zeros(),
            accel_frd_m_s2: Vector3::new(0.0, 0.0, -GRAVITY_M_S2),
            load_pos_ned_m: Vector3::new(0.0, 0.0, CABLE_M + stretch),
            load_vel_ned_m_s: Vector3::zeros(),
            ground: false,
            k: 0,
        }
    }

    /// At rest on the ground (a plane at z = 0, NED), rotors stopped, the payload lying 0.3 m
    /// North of the vehicle on a slack cable: the start of the whole-tick flight (arm, take off).
    pub fn on_ground(g: &Gains) -> Self {
        let mut s = Self::new(g);
        s.motors = MotorModel::new();
        s.load_pos_ned_m = Vector3::new(0.3, 0.0, 0.0);
        s.ground = true;
        s
    }

    /// The cable from the vehicle to the payload \[m, NED\].
    pub fn cable_ned_m(&self) -> Vector3<f32> {
        self.load_pos_ned_m - self.pos_ned_m
    }

    /// The period the next [`CannedFlight::inputs`] belongs to.
    pub fn period(&self) -> usize {
        self.k
    }

    /// The navigation sample of the current period, valid now.
    pub fn inputs(&self) -> Inputs {
        Inputs {
            nav: NavSample {
                t_valid: time(self.k),
                pos_ned_m: self.pos_ned_m,
                vel_ned_m_s: self.vel_ned_m_s,
                q_frd_to_ned: self.q_frd_to_ned,
                gyro_frd_rad_s: self.omega_frd_rad_s,
                accel_frd_m_s2: self.accel_frd_m_s2,
            },
        }
    }

    /// Apply `motors` for one period (zero-order hold) and move to the next period.
    pub fn advance(&mut self, motors: &MotorCommands) {
        let a = self.airframe;
        self.motors.sent(&motors.speed);
        self.motors.propagate(&a, self.motor_tau_s, 0, DT_S);
        let w = self.motors.wrench(&a);
        let h = DT_S / SUBSTEPS as f32;
        let m = self.mass_kg;
        let j = self.inertia_kg_m2;
        let k_cable = PAYLOAD_KG * CABLE_WN_RAD_S * CABLE_WN_RAD_S;
        for _ in 0..SUBSTEPS {
            let rot = self.q_frd_to_ned.to_rotation_matrix();
            let d = self.load_pos_ned_m - self.pos_ned_m;
            let l = d.norm().max(1e-3);
            let u = d / l;
            let stretch_rate = (self.load_vel_ned_m_s - self.vel_ned_m_s).dot(&u);
            let tension_n = (k_cable * (l - CABLE_M) + CABLE_DAMPING_N_S_M * stretch_rate).max(0.0);
            let thrust_ned = rot * (-w.thrust_n * e3());
            let f_vehicle = thrust_ned + scaled(tension_n, u) - scaled(DRAG_N_S_M, self.vel_ned_m_s);
            let mut acc = f_vehicle / m + GRAVITY_M_S2 * e3();
            self.vel_ned_m_s += scaled(h, acc);
            self.pos_ned_m += scaled(h, self.vel_ned_m_s);
            let f_load = scaled(-tension_n, u) - scaled(DRAG_N_S_M, self.load_vel_ned_m_s);
            self.load_vel_ned_m_s += scaled(h, f_load / PAYLOAD_KG + GRAVITY_M_S2 * e3());
            self.load_pos_ned_m += scaled(h, self.load_vel_ned_m_s);
            let om = self.omega_frd_rad_s;
            let omega_dot = (w.torque_frd_nm - om.cross(&j.component_mul(&om))).component_div(&j);
            self.omega_frd_rad_s += scaled(h, omega_dot);
            // The ground holds what would sink into it, without sliding or tipping.
            if self.ground && self.pos_ned_m.z >= 0.0 {
                self.pos_ned_m.z = 0.0;
                self.vel_ned_m_s = Vector3::zeros();
                self.omega_frd_rad_s = Vector3::zeros();
                acc = Vector3::zeros();
            }
            if self.ground && self.load_pos_ned_m.z >= 0.0 {
                self.load_pos_ned_m.z = 0.0;
                self.load_vel_ned_m_s = Vector3::zeros();
            }
            self.q_frd_to_ned *= UnitQuaternion::from_scaled_axis(scaled(h, self.omega_frd_rad_s));
            self.q_frd_to_ned.renormalize();
            // The accelerometer reads the specific force, R^T (a − g e3).
            self.accel_frd_m_s2 = rot.transpose() * (acc - GRAVITY_M_S2 * e3());
        }
        self.k += 1;
    }

    /// Position \[m, NED\] (for the benchmarks' sanity checks).
    pub fn pos_ned_m(&self) -> Vector3<f32> {
        self.pos_ned_m
    }
}

/// `k v`, the same bits as nalgebra's `k * v`, in one copy: the model's integration scales a
/// vector a dozen times a sub-step, and at the M4 image's opt-level "z" each inlined product is a
/// rolled loop of its own (0.5 KB of the flight image's harness, issue 10).
#[inline(never)]
fn scaled(k: f32, v: Vector3<f32>) -> Vector3<f32> {
    k * v
}

/// xorshift64*: deterministic pseudo-random inputs without a rand crate.
pub struct Rng(u64);

impl Rng {
    /// A generator; the same seed gives the same sequence.
    pub fn new(seed: u64) -> Self {
        Self(seed.max(1))
    }
    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        let u = (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32 / (1u64 << 24) as f32;
        lo + (hi - lo) * u
    }
    /// A point of the GP's input space, in `[-2, 2)` per dimension (normalised units).
    pub fn point(&mut self) -> [f32; GP_INPUTS] {
        core::array::from_fn(|_| self.uniform(-2.0, 2.0))
    }
}

/// A smooth target over the input space, inside the GP's prior range (σ_f = 2).
pub fn target(x: &[f32; GP_INPUTS]) -> f32 {
    libm::sinf(x[0]) + 0.5 * libm::cosf(x[1] - x[2]) + 0.2 * x[3] - 0.1 * x[4] * x[4]
}

/// The SOGP configuration of the residual observer (the defaults of `PLB_GP_*`), on unit scales.
pub fn sogp_config() -> SogpConfig<GP_INPUTS> {
    let g = Gains::from_params(&Params::new()).gp;
    SogpConfig {
        length_scale: f64::from(g.length_scale),
        signal_var: f64::from(g.signal_var),
        noise_var: f64::from(g.noise_var),
        novelty_tol: f64::from(g.novelty_tol),
        outlier_sigmas: 5.0,
        offset: [0.0; GP_INPUTS],
        scale: [1.0; GP_INPUTS],
    }
}

/// A SOGP whose budget is full, and a sample whose update is the worst case: novel, so it is
/// added to the N + 1 set, and another basis vector is deleted (the O(N²) downdate of (3.8) on
/// top of the bordering of (3.5)), at the lowest slot found (the most rows to re-triangularise).
#[derive(Clone)]
pub struct FullSogp<const N: usize> {
    /// The full model.
    pub gp: Sogp<N, GP_INPUTS>,
    /// An input whose update gives `AddedAndDeleted { deleted < N }`.
    pub x: [f32; GP_INPUTS],
    /// Its target.
    pub y: f32,
}

/// Fill `out.gp` (any state) to its budget with deterministic samples and find a worst-case
/// sample. In place, because an N = 100 model is 160 KB; `scratch` is a second model's room.
pub fn fill_sogp<const N: usize>(out: &mut FullSogp<N>, scratch: &mut Sogp<N, GP_INPUTS>) {
    let mut rng = Rng::new(0x5eed + N as u64);
    out.gp.reset();
    while out.gp.len() < N {
        let x = rng.point();
        let _ = out.gp.update(&x, target(&x));
    }
    let mut best = loop {
        let x = rng.point();
        let y = target(&x);
        scratch.clone_from(&out.gp);
        if let Ok(Update::AddedAndDeleted { deleted }) = scratch.update(&x, y)
            && deleted < N
        {
            break (deleted, x, y);
        }
        // Keep the model full and moving, so the search ends.
        let _ = out.gp.update(&x, y);
    };
    // The deletion's cost grows with N − j (the rows below the deleted slot j are rotated):
    // with the model held, look among more samples for the smallest j, so that the worst case
    // is the same one at every N.
    for _ in 0..WORST_SEARCH {
        if best.0 == 0 {
            break;
        }
        let x = rng.point();
        let y = target(&x);
        scratch.clone_from(&out.gp);
        if let Ok(Update::AddedAndDeleted { deleted }) = scratch.update(&x, y)
            && deleted < best.0
        {
            best = (deleted, x, y);
        }
    }
    out.x = best.1;
    out.y = best.2;
}

/// Samples [`fill_sogp`] tries, with the model held, for a deletion at a lower slot.
const WORST_SEARCH: usize = 400;

/// An empty SOGP of the [`sogp_config`].
pub fn empty_sogp<const N: usize>() -> Sogp<N, GP_INPUTS> {
    match Sogp::new(sogp_config()) {
        Ok(gp) => gp,
        // No `{e:?}`: the M4 image would link core::fmt's Debug machinery for it (~1 KB).
        Err(_) => panic!("the default GP config is refused"),
    }
}
