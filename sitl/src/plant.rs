//! Physics plant of the SITL: a 6-DOF quadrotor carrying a point-mass payload on a massless rigid
//! cable, with first-order motor lag, spraying mass loss, payload drop, optional drag and wind.
//!
//! Equations are those of the equation sheet (`notes/math.md`, Section 1), which replaces the
//! paper's eq. 1–19:
//! * attitude (1.1)–(1.3): unit quaternion `q_frd_to_ned`, Euler's equations in FRD;
//! * translation and cable on S² (1.5)–(1.11): Lee–Sreenath–Kumar in NED, thrust `-T R e3`,
//!   tension eliminated analytically (1.6); the cable attaches at the CG, so the payload never
//!   torques the body;
//! * spraying (1.16)–(1.17): `m_L_dot = -ρ`, floored at `payload_min_kg`, liquid leaves with the
//!   tank's velocity (velocities stay continuous; no `-ṁ v / m` term);
//! * payload drop (1.18): below [`PAYLOAD_DROP_KG`] or on [`Plant::drop_payload`];
//! * motors (1.19)–(1.21): first-order lag, `f_i = k_f ω_i²`, PX4 quad-X mixer geometry.
//!
//! Frames: world NED (`e3` points down, gravity `+g e3`), body FRD, `v_ned = q_frd_to_ned * v_frd`.
//! Euler angles, where used, are ZYX (yaw, pitch, roll). Units are SI and radians throughout.
//!
//! # Integrator
//! One [`Plant::step`] is one classical RK4 step of the mechanical state
//! `(p, v, qt, ω, q, ω_q)` plus the input-work and carried-energy accumulators. The motors are
//! **not** RK4 states: with the command held (ZOH) over the step, (1.19) has the exact solution
//! `ω_i(s) = ω_cmd,i + (ω_i(0) - ω_cmd,i) e^(-s/τ_m)`, which is used both for the end-of-step
//! rotor speeds and for the rotor speeds at the RK4 stage times. The payload mass is likewise the
//! exact function `m_L(s) = max(m_L(0) - ρ s, m_L,min)`. The thrust and mass seen by the
//! mechanical ODE are therefore exact functions of time within the step, and the work identity
//! holds to RK4 accuracy. After every step `qt` and the cable direction `q` are renormalised and
//! `ω_q` is projected onto the tangent plane of `q` (disable with [`Plant::renormalise`] for
//! drift tests). Recommended step: [`RECOMMENDED_STEP_S`] = 1 ms; the SITL calls `step` ten
//! times per 10 ms control period, holding the motor command.
//!
//! # Non-finite input
//! [`Plant::step`] never panics. A non-finite `speed_cmd[i]` keeps that motor's previous valid
//! command; a non-finite or negative `flow_kg_s` is treated as 0; a wind vector with any
//! non-finite component is treated as zero wind. Each such input is counted in
//! [`Plant::nonfinite_inputs`]. A step with a non-finite or non-positive `h_s`, or whose result
//! is not finite, leaves the state unchanged (time still advances for a valid `h_s`) and is
//! counted in [`Plant::rejected_steps`].

use nalgebra::{Matrix3, Matrix4, Quaternion, SVector, UnitQuaternion, Vector3};
use std::fmt;

/// Payload mass below which the payload is released (drop mode), (1.18) \[kg\].
pub const PAYLOAD_DROP_KG: f64 = 1e-3;
/// Swing angle below which the azimuth β is held at its last value, (1.13) \[rad\].
pub const SWING_AZIMUTH_HOLD_RAD: f64 = 1e-6;
/// Recommended RK4 step \[s\].
pub const RECOMMENDED_STEP_S: f64 = 1e-3;

/// Reaction-torque sign `s_i` of each rotor in PX4 quad-X order: +1 CCW (seen from above), -1 CW.
pub const ROTOR_SPIN: [f64; 4] = [1.0, 1.0, -1.0, -1.0];
/// Rotor position signs `(x_i/d, y_i/d)` in FRD, PX4 quad-X order:
/// 1 front-right, 2 rear-left, 3 front-left, 4 rear-right.
pub const ROTOR_POS_SIGN: [(f64, f64); 4] = [(1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0)];

/// The plant's spray flow input \[kg/s\] for a sprayer that is `on` and pumps `rate_kg_s`:
/// the one rule of serve mode (the autopilot's sprayer output) and of the spraying scenario
/// (its timer).
pub fn spray_flow_kg_s(on: bool, rate_kg_s: f64) -> f64 {
    if on { rate_kg_s } else { 0.0 }
}

/// Vehicle, motor, cable and payload parameters. Defaults: the paper's Table 3 spraying drone
/// as completed in the sheet's §1.7.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// Vehicle mass without payload `m_Q` \[kg\] (17).
    pub mass_vehicle_kg: f64,
    /// Principal inertia about the CG, diag(Jxx, Jyy, Jzz) in FRD \[kg m²\] (2.2, 2.2, 4.0).
    pub inertia_kg_m2: Vector3<f64>,
    /// Rotor offset `d = L_arm/√2` along each body axis \[m\] (0.629).
    pub arm_d_m: f64,
    /// Thrust coefficient `k_f`, `f = k_f ω²` \[N/(rad/s)²\] (1.046e-3).
    pub k_f: f64,
    /// Torque-to-thrust ratio `c_m = k_m/k_f` \[m\] (0.035).
    pub c_m_m: f64,
    /// Maximum rotor speed, `speed_cmd = 1` \[rad/s\] (sqrt(132.4 N / k_f) ≈ 356).
    pub omega_max_rad_s: f64,
    /// Motor time constant `τ_m` \[s\] (0.05). 0 means ideal motors (speed = command).
    pub tau_motor_s: f64,
    /// Cable length `l` \[m\] (0.5).
    pub cable_m: f64,
    /// Initial payload mass `m_L0` \[kg\] (10). 0 means no payload.
    pub payload_kg: f64,
    /// Residual payload (tank) mass that spraying cannot go below, `m_L,min` \[kg\] (1.0, a
    /// proposal: the paper gives no tank mass). Below [`PAYLOAD_DROP_KG`] an emptied tank is
    /// released.
    pub payload_min_kg: f64,
    /// Vehicle quadratic drag `c_DQ`, `F = -c |v_air| v_air` \[N/(m/s)²\] (0).
    pub drag_vehicle: f64,
    /// Payload quadratic drag `c_DL` \[N/(m/s)²\] (0).
    pub drag_payload: f64,
    /// Gravity `g` \[m/s²\] (9.80665).
    pub gravity_m_s2: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        let k_f = 1.046e-3;
        Self {
            mass_vehicle_kg: 17.0,
            inertia_kg_m2: Vector3::new(2.2, 2.2, 4.0),
            arm_d_m: 0.629,
            k_f,
            c_m_m: 0.035,
            omega_max_rad_s: (132.4 / k_f).sqrt(),
            tau_motor_s: 0.05,
            cable_m: 0.5,
            payload_kg: 10.0,
            payload_min_kg: 1.0,
            drag_vehicle: 0.0,
            drag_payload: 0.0,
            gravity_m_s2: 9.80665,
        }
    }
}

/// Why a parameter set or initial state was rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantError {
    /// A parameter is outside its physical range.
    InvalidParam {
        /// Field name in [`PlantParams`].
        field: &'static str,
        /// The offending value.
        value: f64,
        /// What the field must satisfy.
        requirement: &'static str,
    },
    /// The initial state is unusable.
    InvalidState {
        /// Field name in [`PlantState`].
        field: &'static str,
        /// What the field must satisfy.
        requirement: &'static str,
    },
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidParam { field, value, requirement } => {
                write!(f, "invalid plant parameter `{field}` = {value}: must be {requirement}")
            }
            Self::InvalidState { field, requirement } => {
                write!(f, "invalid plant state `{field}`: must be {requirement}")
            }
        }
    }
}

impl std::error::Error for PlantError {}

fn check(field: &'static str, value: f64, ok: bool, requirement: &'static str) -> Result<(), PlantError> {
    if value.is_finite() && ok { Ok(()) } else { Err(PlantError::InvalidParam { field, value, requirement }) }
}

impl PlantParams {
    /// Check every field for a physical value; the error names the first bad field.
    pub fn validate(&self) -> Result<(), PlantError> {
        const POS: &str = "finite and > 0";
        const NONNEG: &str = "finite and >= 0";
        check("mass_vehicle_kg", self.mass_vehicle_kg, self.mass_vehicle_kg > 0.0, POS)?;
        for j in self.inertia_kg_m2.iter() {
            check("inertia_kg_m2", *j, *j > 0.0, POS)?;
        }
        let j = self.inertia_kg_m2;
        for (a, b, c) in [(j.x, j.y, j.z), (j.y, j.z, j.x), (j.z, j.x, j.y)] {
            // A rigid body's principal moments satisfy the triangle inequality.
            check(
                "inertia_kg_m2",
                c,
                a + b >= c * (1.0 - 1e-12),
                "a principal moment no larger than the sum of the other two",
            )?;
        }
        check("arm_d_m", self.arm_d_m, self.arm_d_m > 0.0, POS)?;
        check("k_f", self.k_f, self.k_f > 0.0, POS)?;
        check("c_m_m", self.c_m_m, self.c_m_m >= 0.0, NONNEG)?;
        check("omega_max_rad_s", self.omega_max_rad_s, self.omega_max_rad_s > 0.0, POS)?;
        check("tau_motor_s", self.tau_motor_s, self.tau_motor_s >= 0.0, NONNEG)?;
        check("cable_m", self.cable_m, self.cable_m > 0.0, POS)?;
        check("payload_kg", self.payload_kg, self.payload_kg >= 0.0, NONNEG)?;
        check("payload_min_kg", self.payload_min_kg, self.payload_min_kg >= 0.0, NONNEG)?;
        if self.payload_kg > 0.0 {
            check(
                "payload_min_kg",
                self.payload_min_kg,
                self.payload_min_kg <= self.payload_kg,
                "no larger than payload_kg",
            )?;
        }
        check("drag_vehicle", self.drag_vehicle, self.drag_vehicle >= 0.0, NONNEG)?;
        check("drag_payload", self.drag_payload, self.drag_payload >= 0.0, NONNEG)?;
        check("gravity_m_s2", self.gravity_m_s2, self.gravity_m_s2 >= 0.0, NONNEG)?;
        Ok(())
    }

    /// Rotor speed at which four equal rotors carry `mass_kg` against gravity \[rad/s\].
    pub fn hover_rotor_speed_rad_s(&self, mass_kg: f64) -> f64 {
        (mass_kg * self.gravity_m_s2 / (4.0 * self.k_f)).sqrt()
    }

    /// Mixer matrix `B` of (1.21): `[T, τ_x, τ_y, τ_z]^T = B f` (PX4 quad-X order).
    pub fn mixer_matrix(&self) -> Matrix4<f64> {
        let mut b = Matrix4::zeros();
        for (i, ((xs, ys), s)) in ROTOR_POS_SIGN.iter().zip(ROTOR_SPIN).enumerate() {
            b[(0, i)] = 1.0;
            b[(1, i)] = -ys * self.arm_d_m;
            b[(2, i)] = xs * self.arm_d_m;
            b[(3, i)] = s * self.c_m_m;
        }
        b
    }

    /// Rotor thrusts `f_i = k_f ω_i²` (1.20) \[N\].
    pub fn rotor_thrusts_n(&self, rotor_omega_rad_s: &[f64; 4]) -> [f64; 4] {
        rotor_omega_rad_s.map(|w| self.k_f * w * w)
    }

    /// Collective thrust `T` \[N\] and body torque `τ` \[N m, FRD\] from rotor speeds, (1.20)–(1.21).
    pub fn wrench_from_rotor_speeds(&self, rotor_omega_rad_s: &[f64; 4]) -> (f64, Vector3<f64>) {
        let f = self.rotor_thrusts_n(rotor_omega_rad_s);
        let d = self.arm_d_m;
        let cm = self.c_m_m;
        // Rows of B written out: τ_x = -Σ y_i f_i, τ_y = Σ x_i f_i, τ_z = Σ s_i c_m f_i.
        let thrust_n = f[0] + f[1] + f[2] + f[3];
        let tau_x = -d * f[0] + d * f[1] + d * f[2] - d * f[3];
        let tau_y = d * f[0] - d * f[1] + d * f[2] - d * f[3];
        let tau_z = cm * f[0] + cm * f[1] - cm * f[2] - cm * f[3];
        (thrust_n, Vector3::new(tau_x, tau_y, tau_z))
    }

    /// Spraying floor actually used: `payload_min_kg`, or half the drop threshold when the floor
    /// is below it (an emptied tank is then released at the end of the step).
    fn spray_floor_kg(&self) -> f64 {
        if self.payload_min_kg >= PAYLOAD_DROP_KG { self.payload_min_kg } else { 0.5 * PAYLOAD_DROP_KG }
    }
}

/// Full plant state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Vehicle CG position \[m, NED\].
    pub pos_ned_m: Vector3<f64>,
    /// Vehicle CG velocity \[m/s, NED\].
    pub vel_ned_m_s: Vector3<f64>,
    /// Attitude, body FRD to world NED.
    pub q_frd_to_ned: UnitQuaternion<f64>,
    /// Body rates `[p, q, r]` \[rad/s, FRD\].
    pub omega_frd_rad_s: Vector3<f64>,
    /// Cable unit vector `q` from the vehicle CG to the payload \[NED\]; hover = `e3`.
    pub cable_dir_ned: Vector3<f64>,
    /// Cable angular velocity `ω_q` (`ω_q · q = 0`, `q_dot = ω_q × q`) \[rad/s, NED\].
    pub cable_omega_ned_rad_s: Vector3<f64>,
    /// Rotor speeds `ω_i` \[rad/s\], PX4 quad-X order.
    pub rotor_omega_rad_s: [f64; 4],
    /// Current payload mass `m_L` \[kg\]; 0 when detached.
    pub payload_kg: f64,
    /// Whether the payload hangs on the cable; when false the pendulum is not integrated and
    /// `cable_dir_ned`, `cable_omega_ned_rad_s` are frozen.
    pub payload_attached: bool,
}

/// Plant inputs, held constant (ZOH) over a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantInputs {
    /// Normalised rotor speed commands `ω_cmd,i / ω_max`, clamped to \[0, 1\], PX4 quad-X order.
    pub speed_cmd: [f64; 4],
    /// Spray flow `ρ` \[kg/s\], ≥ 0.
    pub flow_kg_s: f64,
    /// Wind velocity \[m/s, NED\] (the velocity of the air, not the direction it blows from).
    pub wind_ned_m_s: Vector3<f64>,
}

impl Default for PlantInputs {
    fn default() -> Self {
        Self { speed_cmd: [0.0; 4], flow_kg_s: 0.0, wind_ned_m_s: Vector3::zeros() }
    }
}

impl PlantInputs {
    /// PlantInputs that command the given rotor speeds, with no flow and no wind.
    pub fn from_rotor_speeds(params: &PlantParams, rotor_omega_rad_s: &[f64; 4]) -> Self {
        Self { speed_cmd: rotor_omega_rad_s.map(|w| w / params.omega_max_rad_s), ..Self::default() }
    }
}

/// Time derivative of [`PlantState`] at the current state and inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateDerivative {
    /// `p_dot = v` \[m/s, NED\].
    pub pos_dot_ned_m_s: Vector3<f64>,
    /// `v_dot` (1.8) \[m/s², NED\].
    pub vel_dot_ned_m_s2: Vector3<f64>,
    /// `qt_dot = ½ qt ⊗ [0, ω]` (1.1) \[1/s\].
    pub q_dot_frd_to_ned: Quaternion<f64>,
    /// `ω_dot` (1.2) \[rad/s², FRD\].
    pub omega_dot_frd_rad_s2: Vector3<f64>,
    /// `q_dot = ω_q × q` (1.9) \[1/s, NED\]; 0 when detached.
    pub cable_dir_dot_ned_1_s: Vector3<f64>,
    /// `ω_q_dot` (1.10) \[rad/s², NED\]; 0 when detached.
    pub cable_omega_dot_ned_rad_s2: Vector3<f64>,
    /// `ω_i_dot` (1.19) \[rad/s²\]; 0 for ideal motors (`tau_motor_s = 0`).
    pub rotor_omega_dot_rad_s2: [f64; 4],
    /// `m_L_dot = -ρ` (1.16) \[kg/s\]; 0 at the floor or when detached.
    pub payload_kg_dot: f64,
}

/// Accelerations and forces at the current state (sensor truth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accelerations {
    /// Vehicle CG acceleration `v_dot` \[m/s², NED\].
    pub accel_ned_m_s2: Vector3<f64>,
    /// Specific force `f_B = R^T (v_dot - g e3)`, what an ideal accelerometer reads \[m/s², FRD\].
    pub specific_force_frd_m_s2: Vector3<f64>,
    /// Body angular acceleration \[rad/s², FRD\].
    pub angular_accel_frd_rad_s2: Vector3<f64>,
    /// Cable tension `T_c` (1.6) \[N\]; 0 when detached, negative means slack.
    pub cable_tension_n: f64,
    /// Payload acceleration `a_L` (1.11) \[m/s², NED\]; `None` when detached.
    pub payload_accel_ned_m_s2: Option<Vector3<f64>>,
}

// Packed mechanical state for RK4: p, v, qt (i, j, k, w), ω, q, ω_q, work, carried energy.
const N_Y: usize = 21;
type Y = SVector<f64, N_Y>;
const IP: usize = 0;
const IV: usize = 3;
const IQT: usize = 6;
const IW: usize = 10;
const IC: usize = 13;
const IWC: usize = 16;
const IWORK: usize = 19;
const ICARRY: usize = 20;

/// Exogenous signals at one RK4 stage time.
struct Exo {
    rotor_omega_rad_s: [f64; 4],
    payload_kg: f64,
    flow_kg_s: f64,
    wind_ned_m_s: Vector3<f64>,
}

struct Eval {
    y_dot: Y,
    accel_ned_m_s2: Vector3<f64>,
    ang_accel_frd_rad_s2: Vector3<f64>,
    cable_omega_dot: Vector3<f64>,
    cable_tension_n: f64,
    r_frd_to_ned: Matrix3<f64>,
}

fn v3(y: &Y, i: usize) -> Vector3<f64> {
    Vector3::new(y[i], y[i + 1], y[i + 2])
}

fn put3(y: &mut Y, i: usize, v: &Vector3<f64>) {
    y[i] = v.x;
    y[i + 1] = v.y;
    y[i + 2] = v.z;
}

fn pack(s: &PlantState) -> Y {
    let mut y = Y::zeros();
    put3(&mut y, IP, &s.pos_ned_m);
    put3(&mut y, IV, &s.vel_ned_m_s);
    let c = s.q_frd_to_ned.as_ref().coords;
    for k in 0..4 {
        y[IQT + k] = c[k];
    }
    put3(&mut y, IW, &s.omega_frd_rad_s);
    put3(&mut y, IC, &s.cable_dir_ned);
    put3(&mut y, IWC, &s.cable_omega_ned_rad_s);
    y
}

fn quat(y: &Y) -> Quaternion<f64> {
    Quaternion::new(y[IQT + 3], y[IQT], y[IQT + 1], y[IQT + 2])
}

fn quadratic_drag(c: f64, v_air: &Vector3<f64>) -> Vector3<f64> {
    if c == 0.0 { Vector3::zeros() } else { -c * v_air.norm() * v_air }
}

/// Right-hand side of (1.1)–(1.11) with the work and carried-energy integrands appended.
fn eval(p: &PlantParams, attached: bool, y: &Y, exo: &Exo) -> Eval {
    let g = p.gravity_m_s2;
    let m_q = p.mass_vehicle_kg;
    let e3 = Vector3::z();
    let qt = quat(y);
    // R from the normalised quaternion; the state quaternion itself is only renormalised after
    // the step (renormalising inside the stages would not change the RK4 order).
    let r = UnitQuaternion::new_normalize(qt).to_rotation_matrix().into_inner();
    let v = v3(y, IV);
    let w = v3(y, IW);
    let (thrust_n, tau_frd) = p.wrench_from_rotor_speeds(&exo.rotor_omega_rad_s);

    // (1.5): gravity, thrust along -z_B, drag on the air-relative velocity.
    let thrust_ned = -thrust_n * r.column(2).into_owned();
    let drag_q = quadratic_drag(p.drag_vehicle, &(v - exo.wind_ned_m_s));
    let f_q = m_q * g * e3 + thrust_ned + drag_q;

    let mut y_dot = Y::zeros();
    let (accel, tension, wq_dot, power, carried);
    if attached {
        let m_l = exo.payload_kg;
        let l = p.cable_m;
        let cq = v3(y, IC);
        let wq = v3(y, IWC);
        let v_l = v + l * wq.cross(&cq);
        let z_l = y[IP + 2] + l * cq.z;
        let drag_l = quadratic_drag(p.drag_payload, &(v_l - exo.wind_ned_m_s));
        let a_lf = g * e3 + drag_l / m_l;
        let rel = a_lf - f_q / m_q;
        let mu = m_q * m_l / (m_q + m_l);
        // (1.6)
        tension = mu * (cq.dot(&rel) + l * wq.norm_squared());
        // (1.8), (1.9), (1.10)
        accel = (f_q + tension * cq) / m_q;
        wq_dot = cq.cross(&rel) / l;
        put3(&mut y_dot, IC, &wq.cross(&cq));
        put3(&mut y_dot, IWC, &wq_dot);
        power = (thrust_ned + drag_q).dot(&v) + drag_l.dot(&v_l) + tau_frd.dot(&w);
        // (1.17): the sprayed liquid leaves with v_L and carries its kinetic and potential energy.
        carried = exo.flow_kg_s * (0.5 * v_l.norm_squared() - g * z_l);
    } else {
        tension = 0.0;
        accel = f_q / m_q;
        wq_dot = Vector3::zeros();
        power = (thrust_ned + drag_q).dot(&v) + tau_frd.dot(&w);
        carried = 0.0;
    }
    // (1.1), (1.2)
    let qt_dot = qt * Quaternion::from_imag(w) * 0.5;
    let j = p.inertia_kg_m2;
    let jw = j.component_mul(&w);
    let w_dot = (tau_frd - w.cross(&jw)).component_div(&j);

    put3(&mut y_dot, IP, &v);
    put3(&mut y_dot, IV, &accel);
    for k in 0..4 {
        y_dot[IQT + k] = qt_dot.coords[k];
    }
    put3(&mut y_dot, IW, &w_dot);
    y_dot[IWORK] = power;
    y_dot[ICARRY] = carried;
    Eval {
        y_dot,
        accel_ned_m_s2: accel,
        ang_accel_frd_rad_s2: w_dot,
        cable_omega_dot: wq_dot,
        cable_tension_n: tension,
        r_frd_to_ned: r,
    }
}

/// The simulated vehicle: parameters, state, sim time and bookkeeping counters.
#[derive(Debug, Clone)]
pub struct Plant {
    /// Parameters (validated by [`Plant::new`]).
    pub params: PlantParams,
    /// Current state.
    pub state: PlantState,
    /// Simulated time \[s\].
    pub time_s: f64,
    /// Renormalise `qt`, `q` and project `ω_q` after every step (default true). Only drift tests
    /// turn this off.
    pub renormalise: bool,
    /// Steps in which the cable tension was negative at some RK4 stage (slack cable: the rigid
    /// model is kept, the sheet's §1.2 asks only to flag it).
    pub slack_steps: u64,
    /// Non-finite or negative input values replaced by a fallback (see the module docs).
    pub nonfinite_inputs: u64,
    /// Steps rejected for a bad `h_s` or a non-finite result.
    pub rejected_steps: u64,
    /// Work done on the system by thrust, torques and drag, `∫ P dt` (same RK4 as the state) \[J\].
    pub work_in_j: f64,
    /// Energy carried away by the sprayed liquid, `∫ ρ (½|v_L|² - g z_L) dt` \[J\].
    pub energy_carried_j: f64,
    /// Energy `½ m_L |v_L|² - m_L g z_L` the payload took with it when dropped \[J\]. With these,
    /// `energy_j() + energy_carried_j + energy_dropped_j - E0 - work_in_j ≈ 0`.
    pub energy_dropped_j: f64,
    last_speed_cmd: [f64; 4],
    swing_azimuth_rad: f64,
}

impl Plant {
    /// Build a plant after validating `params` and `initial`. The quaternion and cable direction
    /// are normalised and `ω_q` projected; a payload lighter than [`PAYLOAD_DROP_KG`], or one
    /// marked detached, is treated as detached with `payload_kg = 0`.
    pub fn new(params: PlantParams, initial: PlantState) -> Result<Self, PlantError> {
        params.validate()?;
        let s = initial;
        let bad = |field, requirement| Err(PlantError::InvalidState { field, requirement });
        let finite3 = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        if !finite3(&s.pos_ned_m) {
            return bad("pos_ned_m", "finite");
        }
        if !finite3(&s.vel_ned_m_s) {
            return bad("vel_ned_m_s", "finite");
        }
        if !s.q_frd_to_ned.coords.iter().all(|x| x.is_finite()) || s.q_frd_to_ned.norm() < 0.5 {
            return bad("q_frd_to_ned", "a finite unit quaternion");
        }
        if !finite3(&s.omega_frd_rad_s) {
            return bad("omega_frd_rad_s", "finite");
        }
        if !s
            .rotor_omega_rad_s
            .iter()
            .all(|w| w.is_finite() && *w >= 0.0 && *w <= params.omega_max_rad_s * (1.0 + 1e-9))
        {
            return bad("rotor_omega_rad_s", "finite and within [0, omega_max_rad_s]");
        }
        if !(s.payload_kg.is_finite() && s.payload_kg >= 0.0) {
            return bad("payload_kg", "finite and >= 0");
        }
        let mut state = s;
        state.q_frd_to_ned = UnitQuaternion::new_normalize(s.q_frd_to_ned.into_inner());
        state.payload_attached = s.payload_attached && s.payload_kg >= PAYLOAD_DROP_KG;
        if state.payload_attached {
            if !finite3(&s.cable_dir_ned) || s.cable_dir_ned.norm() < 0.5 {
                return bad("cable_dir_ned", "a finite unit vector");
            }
            if !finite3(&s.cable_omega_ned_rad_s) {
                return bad("cable_omega_ned_rad_s", "finite");
            }
            let q = s.cable_dir_ned.normalize();
            state.cable_dir_ned = q;
            state.cable_omega_ned_rad_s = s.cable_omega_ned_rad_s - q.dot(&s.cable_omega_ned_rad_s) * q;
        } else {
            state.payload_kg = 0.0;
        }
        let mut plant = Self {
            params,
            state,
            time_s: 0.0,
            renormalise: true,
            slack_steps: 0,
            nonfinite_inputs: 0,
            rejected_steps: 0,
            work_in_j: 0.0,
            energy_carried_j: 0.0,
            energy_dropped_j: 0.0,
            last_speed_cmd: state.rotor_omega_rad_s.map(|w| w / params.omega_max_rad_s),
            swing_azimuth_rad: 0.0,
        };
        plant.update_swing_azimuth();
        Ok(plant)
    }

    /// Level hover at the origin, at rest, cable vertical (`q = e3`), payload `params.payload_kg`.
    /// Rotors spin at the hover speed of the total mass (`with_payload_trim`) or of the vehicle
    /// alone (17 kg: 200 rad/s; 27 kg: 252 rad/s with the defaults).
    pub fn hover_state(params: &PlantParams, with_payload_trim: bool) -> PlantState {
        let attached = params.payload_kg >= PAYLOAD_DROP_KG;
        let m_l = if attached { params.payload_kg } else { 0.0 };
        let trim_kg = params.mass_vehicle_kg + if with_payload_trim { m_l } else { 0.0 };
        PlantState {
            pos_ned_m: Vector3::zeros(),
            vel_ned_m_s: Vector3::zeros(),
            q_frd_to_ned: UnitQuaternion::identity(),
            omega_frd_rad_s: Vector3::zeros(),
            cable_dir_ned: Vector3::z(),
            cable_omega_ned_rad_s: Vector3::zeros(),
            rotor_omega_rad_s: [params.hover_rotor_speed_rad_s(trim_kg); 4],
            payload_kg: m_l,
            payload_attached: attached,
        }
    }

    /// Replace non-finite or out-of-range inputs by their fallbacks (module docs).
    fn sanitise(&self, u: &PlantInputs) -> (Exo, [f64; 4], u64) {
        let mut bad = 0;
        let mut cmd = self.last_speed_cmd;
        for (c, &x) in cmd.iter_mut().zip(u.speed_cmd.iter()) {
            if x.is_finite() {
                *c = x.clamp(0.0, 1.0);
            } else {
                bad += 1;
            }
        }
        let flow_kg_s = if u.flow_kg_s.is_finite() && u.flow_kg_s >= 0.0 {
            u.flow_kg_s
        } else {
            bad += 1;
            0.0
        };
        let wind_ned_m_s = if u.wind_ned_m_s.iter().all(|x| x.is_finite()) {
            u.wind_ned_m_s
        } else {
            bad += 1;
            Vector3::zeros()
        };
        let exo = Exo {
            rotor_omega_rad_s: self.state.rotor_omega_rad_s,
            payload_kg: self.state.payload_kg,
            flow_kg_s: if self.state.payload_kg > self.params.spray_floor_kg() { flow_kg_s } else { 0.0 },
            wind_ned_m_s,
        };
        (exo, cmd, bad)
    }

    /// Advance by one RK4 step of `h_s` seconds with the inputs held (ZOH). Motors use the exact
    /// solution of (1.19), also at the stage times; see the module docs. Never panics.
    pub fn step(&mut self, u: &PlantInputs, h_s: f64) {
        let (exo0, cmd, bad) = self.sanitise(u);
        self.nonfinite_inputs += bad;
        if !(h_s.is_finite() && h_s > 0.0) {
            self.rejected_steps += 1;
            return;
        }
        self.last_speed_cmd = cmd;
        let p = self.params;
        let attached = self.state.payload_attached;
        let w0 = self.state.rotor_omega_rad_s;
        let w_cmd = cmd.map(|c| c * p.omega_max_rad_s);
        let rotor_at = |s: f64| -> [f64; 4] {
            if s == 0.0 {
                w0
            } else if p.tau_motor_s > 0.0 {
                let decay = (-s / p.tau_motor_s).exp();
                std::array::from_fn(|i| w_cmd[i] + (w0[i] - w_cmd[i]) * decay)
            } else {
                w_cmd
            }
        };
        let m0 = self.state.payload_kg;
        let floor = p.spray_floor_kg();
        let rho = exo0.flow_kg_s;
        let mass_at = |s: f64| -> (f64, f64) {
            if attached && m0 > floor && rho > 0.0 {
                let m = m0 - rho * s;
                if m > floor { (m, rho) } else { (floor, 0.0) }
            } else {
                (m0, 0.0)
            }
        };
        let exo_at = |s: f64| {
            let (m, flow) = mass_at(s);
            Exo {
                rotor_omega_rad_s: rotor_at(s),
                payload_kg: m,
                flow_kg_s: flow,
                wind_ned_m_s: exo0.wind_ned_m_s,
            }
        };

        let y0 = pack(&self.state);
        let half = 0.5 * h_s;
        let e_mid = exo_at(half);
        let k1 = eval(&p, attached, &y0, &exo_at(0.0));
        let k2 = eval(&p, attached, &(y0 + k1.y_dot * half), &e_mid);
        let k3 = eval(&p, attached, &(y0 + k2.y_dot * half), &e_mid);
        let k4 = eval(&p, attached, &(y0 + k3.y_dot * h_s), &exo_at(h_s));
        let y1 = y0 + (k1.y_dot + (k2.y_dot + k3.y_dot) * 2.0 + k4.y_dot) * (h_s / 6.0);
        self.time_s += h_s;
        if !y1.iter().all(|x| x.is_finite()) {
            self.rejected_steps += 1;
            return;
        }
        if attached && [&k1, &k2, &k3, &k4].iter().any(|k| k.cable_tension_n < 0.0) {
            self.slack_steps += 1;
        }

        let s = &mut self.state;
        s.pos_ned_m = v3(&y1, IP);
        s.vel_ned_m_s = v3(&y1, IV);
        let qt = quat(&y1);
        s.q_frd_to_ned = if self.renormalise {
            UnitQuaternion::new_normalize(qt)
        } else {
            UnitQuaternion::new_unchecked(qt)
        };
        s.omega_frd_rad_s = v3(&y1, IW);
        if attached {
            let mut q = v3(&y1, IC);
            let mut wq = v3(&y1, IWC);
            if self.renormalise {
                q.normalize_mut();
                wq -= q.dot(&wq) * q;
            }
            s.cable_dir_ned = q;
            s.cable_omega_ned_rad_s = wq;
        }
        s.rotor_omega_rad_s = rotor_at(h_s);
        s.payload_kg = mass_at(h_s).0;
        self.work_in_j += y1[IWORK];
        self.energy_carried_j += y1[ICARRY];
        if attached && s.payload_kg < PAYLOAD_DROP_KG {
            self.drop_payload();
        }
        self.update_swing_azimuth();
    }

    /// Release the payload (1.18): `m_L = 0`, the vehicle velocity is unchanged, the cable state
    /// is frozen for logging and no longer integrated. The released payload is not simulated.
    pub fn drop_payload(&mut self) {
        if !self.state.payload_attached {
            return;
        }
        self.energy_dropped_j += self.payload_energy_j();
        self.state.payload_attached = false;
        self.state.payload_kg = 0.0;
    }

    fn payload_energy_j(&self) -> f64 {
        match (self.payload_pos_ned_m(), self.payload_vel_ned_m_s()) {
            (Some(p_l), Some(v_l)) => {
                let m_l = self.state.payload_kg;
                0.5 * m_l * v_l.norm_squared() - m_l * self.params.gravity_m_s2 * p_l.z
            }
            _ => 0.0,
        }
    }

    fn update_swing_azimuth(&mut self) {
        let q = self.state.cable_dir_ned;
        let (alpha, beta) = swing_from_dir(&q);
        if alpha >= SWING_AZIMUTH_HOLD_RAD {
            self.swing_azimuth_rad = beta;
        }
    }

    fn eval_now(&self, u: &PlantInputs) -> (Eval, Exo) {
        let (exo, _, _) = self.sanitise(u);
        let e = eval(&self.params, self.state.payload_attached, &pack(&self.state), &exo);
        (e, exo)
    }

    /// Cable tension `T_c` (1.6) at the current state and rotor speeds \[N\] (`u` supplies the
    /// wind for drag); 0 when detached, negative when the rigid model would push (slack cable).
    pub fn cable_tension_n(&self, u: &PlantInputs) -> f64 {
        self.eval_now(u).0.cable_tension_n
    }

    /// Full state derivative at the current state, rotor speeds and inputs.
    pub fn derivatives(&self, u: &PlantInputs) -> StateDerivative {
        let (e, exo) = self.eval_now(u);
        let (_, cmd, _) = self.sanitise(u);
        let p = &self.params;
        let rotor_dot = std::array::from_fn(|i| {
            if p.tau_motor_s > 0.0 {
                (cmd[i] * p.omega_max_rad_s - self.state.rotor_omega_rad_s[i]) / p.tau_motor_s
            } else {
                0.0
            }
        });
        let yd = &e.y_dot;
        StateDerivative {
            pos_dot_ned_m_s: v3(yd, IP),
            vel_dot_ned_m_s2: v3(yd, IV),
            q_dot_frd_to_ned: quat(yd),
            omega_dot_frd_rad_s2: v3(yd, IW),
            cable_dir_dot_ned_1_s: v3(yd, IC),
            cable_omega_dot_ned_rad_s2: v3(yd, IWC),
            rotor_omega_dot_rad_s2: rotor_dot,
            payload_kg_dot: if self.state.payload_attached { -exo.flow_kg_s } else { 0.0 },
        }
    }

    /// Vehicle and payload accelerations, accelerometer specific force and angular acceleration
    /// at the current state and rotor speeds.
    pub fn accelerations(&self, u: &PlantInputs) -> Accelerations {
        let (e, _) = self.eval_now(u);
        let g_ned = self.params.gravity_m_s2 * Vector3::z();
        let payload_accel = self.state.payload_attached.then(|| {
            let q = self.state.cable_dir_ned;
            let wq = self.state.cable_omega_ned_rad_s;
            // (1.11)
            e.accel_ned_m_s2 + self.params.cable_m * (e.cable_omega_dot.cross(&q) + wq.cross(&wq.cross(&q)))
        });
        Accelerations {
            accel_ned_m_s2: e.accel_ned_m_s2,
            specific_force_frd_m_s2: e.r_frd_to_ned.transpose() * (e.accel_ned_m_s2 - g_ned),
            angular_accel_frd_rad_s2: e.ang_accel_frd_rad_s2,
            cable_tension_n: e.cable_tension_n,
            payload_accel_ned_m_s2: payload_accel,
        }
    }

    /// Swing angles (1.13) in the world frame: `α` from the downward vertical in \[0, π\], azimuth
    /// `β` from North toward East in (-π, π], held at its last value while `α < 1e-6`.
    pub fn swing_angles(&self) -> (f64, f64) {
        let (alpha, beta) = swing_from_dir(&self.state.cable_dir_ned);
        if alpha < SWING_AZIMUTH_HOLD_RAD { (alpha, self.swing_azimuth_rad) } else { (alpha, beta) }
    }

    /// Payload position `p + l q` (1.11) \[m, NED\]; `None` when detached.
    pub fn payload_pos_ned_m(&self) -> Option<Vector3<f64>> {
        let s = &self.state;
        s.payload_attached.then(|| s.pos_ned_m + self.params.cable_m * s.cable_dir_ned)
    }

    /// Payload velocity `v + l ω_q × q` (1.11) \[m/s, NED\]; `None` when detached.
    pub fn payload_vel_ned_m_s(&self) -> Option<Vector3<f64>> {
        let s = &self.state;
        s.payload_attached
            .then(|| s.vel_ned_m_s + self.params.cable_m * s.cable_omega_ned_rad_s.cross(&s.cable_dir_ned))
    }

    /// Total mass currently flying (vehicle plus attached payload) \[kg\].
    pub fn total_mass_kg(&self) -> f64 {
        self.params.mass_vehicle_kg + self.state.payload_kg
    }

    /// Centre of mass of vehicle and payload \[m, NED\].
    pub fn com_pos_ned_m(&self) -> Vector3<f64> {
        let m_q = self.params.mass_vehicle_kg;
        let p_l = self.payload_pos_ned_m().unwrap_or(self.state.pos_ned_m);
        (m_q * self.state.pos_ned_m + self.state.payload_kg * p_l) / self.total_mass_kg()
    }

    /// Centre-of-mass velocity \[m/s, NED\].
    pub fn com_vel_ned_m_s(&self) -> Vector3<f64> {
        let m_q = self.params.mass_vehicle_kg;
        let v_l = self.payload_vel_ned_m_s().unwrap_or(self.state.vel_ned_m_s);
        (m_q * self.state.vel_ned_m_s + self.state.payload_kg * v_l) / self.total_mass_kg()
    }

    /// Mechanical energy (§1.8 B) `½m_Q|v|² + ½m_L|v_L|² + ½ω^T J ω − m_Q g z − m_L g z_L` \[J\].
    pub fn energy_j(&self) -> f64 {
        let s = &self.state;
        let p = &self.params;
        let w = s.omega_frd_rad_s;
        0.5 * p.mass_vehicle_kg * s.vel_ned_m_s.norm_squared()
            + 0.5 * w.dot(&p.inertia_kg_m2.component_mul(&w))
            - p.mass_vehicle_kg * p.gravity_m_s2 * s.pos_ned_m.z
            + self.payload_energy_j()
    }

    /// Rotor thrusts `k_f ω_i²` at the current rotor speeds \[N\].
    pub fn rotor_thrusts_n(&self) -> [f64; 4] {
        self.params.rotor_thrusts_n(&self.state.rotor_omega_rad_s)
    }

    /// Collective thrust \[N\] and body torque \[N m, FRD\] at the current rotor speeds (1.21).
    pub fn wrench(&self) -> (f64, Vector3<f64>) {
        self.params.wrench_from_rotor_speeds(&self.state.rotor_omega_rad_s)
    }
}

/// (1.13) for a cable direction: `(α, β)` without the azimuth hold.
fn swing_from_dir(q: &Vector3<f64>) -> (f64, f64) {
    ((q.x * q.x + q.y * q.y).sqrt().atan2(q.z), q.y.atan2(q.x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix5, Vector5};
    use proptest::prelude::*;

    const H_S: f64 = RECOMMENDED_STEP_S;
    /// Control period of the SITL: commands are held over 10 plant steps.
    const CTRL_STEPS: usize = 10;

    fn hover_plant(with_payload: bool) -> Plant {
        let p = PlantParams::default();
        Plant::new(p, Plant::hover_state(&p, with_payload)).unwrap()
    }

    /// Commands that hold the current rotor speeds exactly (speed = cmd · ω_max).
    fn exact_hold(plant: &mut Plant) -> PlantInputs {
        let u = PlantInputs::from_rotor_speeds(&plant.params, &plant.state.rotor_omega_rad_s);
        plant.state.rotor_omega_rad_s = u.speed_cmd.map(|c| c * plant.params.omega_max_rad_s);
        u
    }

    /// Excitation around hover for the invariant tests: sinusoidal collective, roll, pitch and
    /// yaw commands on top of a crude attitude and altitude PD (so the vehicle stays near level
    /// and near its start instead of flying off on a mean tilt). The invariants hold for any
    /// input; this only keeps the flight plausible.
    fn forcing(plant: &Plant) -> PlantInputs {
        let p = &plant.params;
        let s = &plant.state;
        let t = plant.time_s;
        let trim = p.hover_rotor_speed_rad_s(plant.total_mass_kg()) / p.omega_max_rad_s;
        let (roll, pitch, yaw) = s.q_frd_to_ned.euler_angles();
        let w = s.omega_frd_rad_s;
        let coll = 0.02 * (0.7 * t).cos() + 0.05 * s.pos_ned_m.z + 0.07 * s.vel_ned_m_s.z;
        let d_roll = 0.005 * (1.9 * t).cos() - 0.06 * roll - 0.028 * w.x;
        let d_pitch = 0.005 * (2.3 * t).cos() - 0.06 * pitch - 0.028 * w.y;
        let d_yaw = 0.03 * (1.3 * t).cos() - 0.49 * yaw - 0.45 * w.z;
        // Differential patterns from the rows of B: roll -++-, pitch +-+-, yaw ++--.
        let pat = [(-1.0, 1.0, 1.0), (1.0, -1.0, 1.0), (1.0, 1.0, -1.0), (-1.0, -1.0, -1.0)];
        let mut u = PlantInputs::default();
        for (c, (r, pp, y)) in u.speed_cmd.iter_mut().zip(pat) {
            *c = trim * (1.0 + coll + r * d_roll + pp * d_pitch + y * d_yaw);
        }
        u
    }

    fn run_forced(plant: &mut Plant, seconds: f64, flow_kg_s: f64, mut each: impl FnMut(&Plant)) {
        let periods = (seconds / (H_S * CTRL_STEPS as f64)).round() as usize;
        for _ in 0..periods {
            let mut u = forcing(plant);
            u.flow_kg_s = flow_kg_s;
            for _ in 0..CTRL_STEPS {
                plant.step(&u, H_S);
                each(plant);
            }
        }
    }

    fn max_abs(v: &[f64]) -> f64 {
        v.iter().fold(0.0, |a, x| a.max(x.abs()))
    }

    // Brief A / sheet D: hover equilibrium.
    #[test]
    fn hover_with_payload_has_zero_derivatives_and_weight_tension() {
        let mut plant = hover_plant(true);
        let u = exact_hold(&mut plant);
        let (t, tau) = plant.wrench();
        assert!((t - 27.0 * 9.80665).abs() < 1e-10, "T = {t}");
        assert_eq!(tau, Vector3::zeros());
        let d = plant.derivatives(&u);
        let all = [
            d.pos_dot_ned_m_s.as_slice(),
            d.vel_dot_ned_m_s2.as_slice(),
            d.q_dot_frd_to_ned.coords.as_slice(),
            d.omega_dot_frd_rad_s2.as_slice(),
            d.cable_dir_dot_ned_1_s.as_slice(),
            d.cable_omega_dot_ned_rad_s2.as_slice(),
            &d.rotor_omega_dot_rad_s2,
            &[d.payload_kg_dot],
        ]
        .concat();
        assert!(max_abs(&all) <= 1e-12, "max derivative {}", max_abs(&all));
        let tc = plant.cable_tension_n(&u);
        assert!((tc - 98.0665).abs() < 1e-10, "T_c = {tc}");
    }

    #[test]
    fn hover_without_payload_has_zero_derivatives() {
        let p = PlantParams { payload_kg: 0.0, ..PlantParams::default() };
        let mut plant = Plant::new(p, Plant::hover_state(&p, true)).unwrap();
        assert!(!plant.state.payload_attached);
        let u = exact_hold(&mut plant);
        let w = plant.state.rotor_omega_rad_s[0];
        assert!((w - 200.0).abs() < 0.5, "17 kg hover at {w} rad/s");
        let d = plant.derivatives(&u);
        assert!(d.vel_dot_ned_m_s2.norm() < 1e-12);
        assert_eq!(plant.cable_tension_n(&u), 0.0);
    }

    #[test]
    fn accelerometer_reads_minus_g_at_hover() {
        let mut plant = hover_plant(true);
        let u = exact_hold(&mut plant);
        let f = plant.accelerations(&u).specific_force_frd_m_s2;
        assert!((f - Vector3::new(0.0, 0.0, -9.80665)).norm() < 1e-12, "{f}");
    }

    // Brief B / sheet B: work–energy with motor lag and varying commands.
    #[test]
    fn work_energy_identity_holds_under_varying_commands() {
        let mut plant = hover_plant(true);
        plant.state.cable_omega_ned_rad_s = Vector3::new(0.2, -0.1, 0.0);
        let e0 = plant.energy_j();
        let mut worst = 0.0_f64;
        let (mut scale, mut alpha_max, mut tilt_max, mut dist_max) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        run_forced(&mut plant, 20.0, 0.0, |pl| {
            worst = worst.max((pl.energy_j() - e0 - pl.work_in_j).abs());
            scale = scale.max(pl.work_in_j.abs());
            alpha_max = alpha_max.max(pl.swing_angles().0);
            tilt_max = tilt_max.max((pl.state.q_frd_to_ned * Vector3::z()).z.acos());
            dist_max = dist_max.max(pl.state.pos_ned_m.norm());
        });
        eprintln!(
            "work-energy: max |E - E0 - W| = {worst:.3e} J, max |W| = {scale:.1} J, \
             max swing {:.1} deg, max tilt {:.1} deg, max excursion {dist_max:.2} m",
            alpha_max.to_degrees(),
            tilt_max.to_degrees()
        );
        assert!(alpha_max > 2f64.to_radians(), "forcing must swing the payload");
        assert!(scale > 10.0, "forcing too weak: {scale}");
        assert!(worst < 1e-4, "{worst}");
        assert_eq!(plant.slack_steps, 0);
    }

    fn free_flight_plant() -> Plant {
        let p = PlantParams::default();
        let mut s = Plant::hover_state(&p, true);
        s.rotor_omega_rad_s = [0.0; 4];
        s.vel_ned_m_s = Vector3::new(1.0, -2.0, 0.5);
        s.omega_frd_rad_s = Vector3::new(0.3, -0.2, 0.5);
        s.q_frd_to_ned = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.4);
        let a = 20f64.to_radians();
        s.cable_dir_ned = Vector3::new(a.sin() * 0.6, a.sin() * 0.8, a.cos());
        s.cable_omega_ned_rad_s = s.cable_dir_ned.cross(&Vector3::new(0.3, 1.0, 0.2)) * 1.5;
        Plant::new(p, s).unwrap()
    }

    // Brief C / sheet C: free flight invariants.
    #[test]
    fn free_flight_conserves_energy_momentum_and_com_falls_at_g() {
        let mut plant = free_flight_plant();
        let u = PlantInputs::default();
        let e0 = plant.energy_j();
        let c0 = plant.com_pos_ned_m();
        let vc0 = plant.com_vel_ned_m_s();
        let wq0 = plant.state.cable_omega_ned_rad_s;
        let l_body = |pl: &Plant| {
            pl.state.q_frd_to_ned * pl.params.inertia_kg_m2.component_mul(&pl.state.omega_frd_rad_s)
        };
        let l0 = l_body(&plant);
        let g: Vector3<f64> = 9.80665 * Vector3::z();
        let (mut de, mut dc, mut dl, mut dwq) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        // 20 s with thrust off and no drag (the CoM falls about 2 km).
        for _ in 0..20_000 {
            plant.step(&u, H_S);
            let t = plant.time_s;
            de = de.max((plant.energy_j() - e0).abs());
            dc = dc.max((plant.com_pos_ned_m() - (c0 + vc0 * t + 0.5 * g * t * t)).norm());
            dl = dl.max((l_body(&plant) - l0).norm());
            dwq = dwq.max((plant.state.cable_omega_ned_rad_s.norm() - wq0.norm()).abs());
        }
        eprintln!("free flight: dE {de:.2e} J, dCoM {dc:.2e} m, dL {dl:.2e}, d|w_q| {dwq:.2e}");
        // The potential energy reaches ~5e5 J: bound the drift relative to it.
        let e_scale = plant.total_mass_kg() * 9.80665 * (plant.com_pos_ned_m().z - c0.z).abs();
        assert!(de < 1e-12 * e_scale, "{de} of {e_scale}");
        assert!(dc < 1e-9, "{dc}");
        assert!(dl < 1e-10, "{dl}");
        assert!(dwq < 1e-12, "{dwq}");
        // T_c = μ l |ω_q|² in free flight.
        let mu = 17.0 * 10.0 / 27.0;
        let tc = plant.cable_tension_n(&u);
        assert!((tc - mu * 0.5 * wq0.norm_squared()).abs() < 1e-9);
    }

    // Brief G: the CoM falls at g whatever the swing (thrust off).
    proptest! {
        #[test]
        fn free_fall_com_accelerates_at_g_regardless_of_swing(
            alpha in 0.0..3.0_f64, beta in -3.1..3.1_f64,
            wq in prop::array::uniform3(-5.0..5.0_f64),
            w in prop::array::uniform3(-3.0..3.0_f64),
            roll in -3.0..3.0_f64, pitch in -1.5..1.5_f64, yaw in -3.0..3.0_f64,
        ) {
            let p = PlantParams::default();
            let mut s = Plant::hover_state(&p, true);
            s.rotor_omega_rad_s = [0.0; 4];
            s.q_frd_to_ned = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            s.omega_frd_rad_s = Vector3::from(w);
            s.cable_dir_ned = Vector3::new(alpha.sin() * beta.cos(), alpha.sin() * beta.sin(), alpha.cos());
            s.cable_omega_ned_rad_s = Vector3::from(wq);
            let plant = Plant::new(p, s).unwrap();
            let a = plant.accelerations(&PlantInputs::default());
            let a_com = (17.0 * a.accel_ned_m_s2 + 10.0 * a.payload_accel_ned_m_s2.unwrap()) / 27.0;
            prop_assert!((a_com - 9.80665 * Vector3::<f64>::z()).norm() < 1e-12, "{}", a_com);
            prop_assert!(a.cable_tension_n >= 0.0);
        }
    }

    // Sheet A: the S² model equals the Lagrange form (1.12) in the paper's angles.
    proptest! {
        #[test]
        fn s2_model_matches_lagrange_form(
            alpha in 0.05..1.5_f64, beta in -3.1..3.1_f64,
            ad in -3.0..3.0_f64, bd in -3.0..3.0_f64,
            roll in -0.8..0.8_f64, pitch in -0.8..0.8_f64, yaw in -3.0..3.0_f64,
            thrust_kg in 0.0..50.0_f64,
        ) {
            let p = PlantParams::default();
            let (m_q, m_l, l, g) = (17.0, 10.0, 0.5, 9.80665);
            let mut s = Plant::hover_state(&p, true);
            s.q_frd_to_ned = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            s.rotor_omega_rad_s = [p.hover_rotor_speed_rad_s(thrust_kg); 4];
            let (sa, ca, sb, cb) = (alpha.sin(), alpha.cos(), beta.sin(), beta.cos());
            let q = Vector3::new(sa * cb, sa * sb, ca);
            let q_a = Vector3::new(ca * cb, ca * sb, -sa);
            let q_b = Vector3::new(-sa * sb, sa * cb, 0.0);
            let q_dot = q_a * ad + q_b * bd;
            s.cable_dir_ned = q;
            s.cable_omega_ned_rad_s = q.cross(&q_dot);
            let plant = Plant::new(p, s).unwrap();
            let thrust = plant.wrench().0;
            let a = plant.accelerations(&PlantInputs::default());
            let d = plant.derivatives(&PlantInputs::default());
            let wq = plant.state.cable_omega_ned_rad_s;
            let q_ddot = d.cable_omega_dot_ned_rad_s2.cross(&q) + wq.cross(&wq.cross(&q));

            // (1.12) M x + h + G = F, x = [p_ddot, α_ddot, β_ddot].
            let mut mm = Matrix5::zeros();
            for i in 0..3 {
                mm[(i, i)] = m_q + m_l;
                mm[(i, 3)] = m_l * l * q_a[i];
                mm[(3, i)] = m_l * l * q_a[i];
                mm[(i, 4)] = m_l * l * q_b[i];
                mm[(4, i)] = m_l * l * q_b[i];
            }
            mm[(3, 3)] = m_l * l * l;
            mm[(4, 4)] = m_l * l * l * sa * sa;
            let h_p = m_l * l * (-q * ad * ad + Vector3::new(-ca * sb, ca * cb, 0.0) * 2.0 * ad * bd
                + Vector3::new(-sa * cb, -sa * sb, 0.0) * bd * bd);
            let h_a = -m_l * l * l * sa * ca * bd * bd;
            let h_b = 2.0 * m_l * l * l * sa * ca * ad * bd;
            let r_e3 = plant.state.q_frd_to_ned * Vector3::z();
            let f_p = -thrust * r_e3 + (m_q + m_l) * g * Vector3::z() - h_p;
            let rhs = Vector5::new(f_p.x, f_p.y, f_p.z, -h_a - m_l * g * l * sa, -h_b);
            let x = mm.lu().solve(&rhs).unwrap();
            let p_ddot = Vector3::new(x[0], x[1], x[2]);
            let q_aa = -q;
            let q_ab = Vector3::new(-ca * sb, ca * cb, 0.0);
            let q_bb = Vector3::new(-sa * cb, -sa * sb, 0.0);
            let q_ddot_lag = q_a * x[3] + q_b * x[4] + q_aa * ad * ad + q_ab * 2.0 * ad * bd + q_bb * bd * bd;
            prop_assert!((p_ddot - a.accel_ned_m_s2).norm() < 1e-11, "{} vs {}", p_ddot, a.accel_ned_m_s2);
            prop_assert!((q_ddot_lag - q_ddot).norm() < 1e-10, "{} vs {}", q_ddot_lag, q_ddot);
        }
    }

    // Brief D / sheet E: constraint drift without renormalisation.
    #[test]
    fn cable_constraint_drift_without_renormalisation_is_small() {
        let mut plant = hover_plant(true);
        plant.renormalise = false;
        plant.state.cable_omega_ned_rad_s = Vector3::new(0.3, -0.2, 0.0);
        let (mut dn, mut dp, mut dqt) = (0.0_f64, 0.0_f64, 0.0_f64);
        run_forced(&mut plant, 100.0, 0.0, |pl| {
            let q = pl.state.cable_dir_ned;
            dn = dn.max((q.norm() - 1.0).abs());
            dp = dp.max(q.dot(&pl.state.cable_omega_ned_rad_s).abs());
            dqt = dqt.max((pl.state.q_frd_to_ned.as_ref().norm() - 1.0).abs());
        });
        eprintln!("drift over 100 s: ||q|-1| {dn:.2e}, |q.w_q| {dp:.2e}, ||qt|-1| {dqt:.2e}");
        assert!(dn < 1e-8 && dp < 1e-8 && dqt < 1e-8, "{dn} {dp} {dqt}");
        let (alpha, _) = plant.swing_angles();
        assert!(alpha > 1e-3, "the forcing must swing the payload");
    }

    // Brief E / sheet G: small-swing period with the attitude level.
    #[test]
    fn small_swing_period_matches_omega_sw() {
        let mut plant = hover_plant(true);
        let u = exact_hold(&mut plant);
        let a = 3f64.to_radians();
        plant.state.cable_dir_ned = Vector3::new(a.sin(), 0.0, a.cos());
        let mut crossings = Vec::new();
        let mut prev = plant.state.cable_dir_ned.x;
        while plant.time_s < 12.0 {
            plant.step(&u, H_S);
            let x = plant.state.cable_dir_ned.x;
            if prev > 0.0 && x <= 0.0 {
                // Linear interpolation of the downward zero crossing.
                crossings.push(plant.time_s - H_S * x / (x - prev));
            }
            prev = x;
        }
        assert_eq!(plant.state.q_frd_to_ned, UnitQuaternion::identity());
        let n = crossings.len() - 1;
        let period = (crossings[n] - crossings[0]) / n as f64;
        let w_sw = (27.0 * 9.80665 / (17.0 * 0.5_f64)).sqrt();
        let expected = 2.0 * std::f64::consts::PI / w_sw;
        eprintln!("swing period {period:.5} s vs 2π/ω_sw {expected:.5} s (ω_sw {w_sw:.3} rad/s)");
        assert!((w_sw - 5.58).abs() < 0.005);
        assert!(((period - expected) / expected).abs() < 0.005);
    }

    // Brief F / sheet F: spraying energy balance.
    #[test]
    fn spraying_energy_balance_closes() {
        let p = PlantParams { payload_min_kg: 1.0, ..PlantParams::default() };
        let mut plant = Plant::new(p, Plant::hover_state(&p, true)).unwrap();
        plant.state.cable_omega_ned_rad_s = Vector3::new(0.2, 0.3, 0.0);
        let e0 = plant.energy_j();
        let mut worst = 0.0_f64;
        run_forced(&mut plant, 50.0, 0.1, |pl| {
            let r = pl.energy_j() + pl.energy_carried_j - e0 - pl.work_in_j;
            worst = worst.max(r.abs());
        });
        eprintln!(
            "spraying: max |E + E_carried - E0 - W| = {worst:.3e} J (E_carried {:.1} J, W {:.1} J)",
            plant.energy_carried_j, plant.work_in_j
        );
        assert!((plant.state.payload_kg - 5.0).abs() < 1e-9);
        assert!(plant.energy_carried_j.abs() > 1.0);
        assert!(worst < 1e-4, "{worst}");
    }

    #[test]
    fn spraying_mass_follows_flow_then_floor() {
        let p = PlantParams { payload_min_kg: 7.0, ..PlantParams::default() };
        let mut plant = Plant::new(p, Plant::hover_state(&p, true)).unwrap();
        let mut u = exact_hold(&mut plant);
        u.flow_kg_s = 0.1;
        for k in 1..=50_000 {
            plant.step(&u, H_S);
            let t = k as f64 * H_S;
            let expected = (10.0 - 0.1 * t).max(7.0);
            assert!((plant.state.payload_kg - expected).abs() < 1e-9, "t {t}");
        }
        assert_eq!(plant.state.payload_kg, 7.0);
        assert!(plant.state.payload_attached);
        assert_eq!(plant.derivatives(&u).payload_kg_dot, 0.0);
    }

    #[test]
    fn spraying_does_not_accelerate_anything() {
        // (1.17): no spurious -ṁ v / m term, even in motion.
        let mut plant = free_flight_plant();
        let u0 = exact_hold(&mut plant);
        let mut u1 = u0;
        u1.flow_kg_s = 0.5;
        let (d0, d1) = (plant.derivatives(&u0), plant.derivatives(&u1));
        assert_eq!(d0.vel_dot_ned_m_s2, d1.vel_dot_ned_m_s2);
        assert_eq!(d0.cable_omega_dot_ned_rad_s2, d1.cable_omega_dot_ned_rad_s2);
        assert_eq!(d1.payload_kg_dot, -0.5);
    }

    #[test]
    fn tank_emptied_below_drop_threshold_is_released() {
        let p = PlantParams { payload_min_kg: 0.0, payload_kg: 0.05, ..PlantParams::default() };
        let mut plant = Plant::new(p, Plant::hover_state(&p, false)).unwrap();
        let mut u = exact_hold(&mut plant);
        u.flow_kg_s = 0.1;
        for _ in 0..1000 {
            plant.step(&u, H_S);
        }
        assert!(!plant.state.payload_attached);
        assert_eq!(plant.state.payload_kg, 0.0);
        assert!(plant.state.vel_ned_m_s.iter().all(|x| x.is_finite()));
    }

    // Brief H: signs.
    #[test]
    fn collective_above_hover_climbs() {
        let mut plant = hover_plant(true);
        let u = PlantInputs {
            speed_cmd: [plant.state.rotor_omega_rad_s[0] * 1.05 / plant.params.omega_max_rad_s; 4],
            ..PlantInputs::default()
        };
        for _ in 0..500 {
            plant.step(&u, H_S);
        }
        assert!(plant.state.vel_ned_m_s.z < -0.1, "{}", plant.state.vel_ned_m_s);
        assert!(plant.state.pos_ned_m.z < 0.0);
        assert!(plant.state.omega_frd_rad_s.norm() == 0.0);
    }

    #[test]
    fn motor_one_alone_rolls_left_pitches_up_yaws_right() {
        let p = PlantParams::default();
        let (_, tau) = p.wrench_from_rotor_speeds(&[300.0, 0.0, 0.0, 0.0]);
        assert!(tau.x < 0.0 && tau.y > 0.0 && tau.z > 0.0, "{tau}");
        // Front-right faster than the others: left wing down (p < 0), nose up (q > 0), CCW
        // reaction turns the nose clockwise seen from above (r > 0).
        let mut plant = hover_plant(true);
        let mut u = exact_hold(&mut plant);
        u.speed_cmd[0] *= 1.05;
        for _ in 0..200 {
            plant.step(&u, H_S);
        }
        let w = plant.state.omega_frd_rad_s;
        assert!(w.x < 0.0 && w.y > 0.0 && w.z > 0.0, "{w}");
        let (roll, pitch, yaw) = plant.state.q_frd_to_ned.euler_angles();
        assert!(roll < 0.0 && pitch > 0.0 && yaw > 0.0);
    }

    #[test]
    fn tilt_accelerates_toward_the_lowered_side() {
        // Positive pitch (nose up) pushes toward -x (south); positive roll toward +y (east).
        let p = PlantParams::default();
        for (roll, pitch, expect) in
            [(0.0, 0.1, Vector3::new(-1.0, 0.0, 0.0)), (0.1, 0.0, Vector3::new(0.0, 1.0, 0.0))]
        {
            let mut s = Plant::hover_state(&p, true);
            s.q_frd_to_ned = UnitQuaternion::from_euler_angles(roll, pitch, 0.0);
            s.payload_attached = false;
            let plant = Plant::new(p, s).unwrap();
            let a = plant.accelerations(&PlantInputs::default()).accel_ned_m_s2;
            assert!(a.dot(&expect) > 1.0, "{a}");
        }
    }

    #[test]
    fn mixer_matrix_times_sheet_inverse_is_identity() {
        let p = PlantParams::default();
        let (d, cm) = (p.arm_d_m, p.c_m_m);
        // (1.22), written out as in the sheet.
        let mut b_inv = Matrix4::zeros();
        let rows = [
            [1.0, -1.0 / d, 1.0 / d, 1.0 / cm],
            [1.0, 1.0 / d, -1.0 / d, 1.0 / cm],
            [1.0, 1.0 / d, 1.0 / d, -1.0 / cm],
            [1.0, -1.0 / d, -1.0 / d, -1.0 / cm],
        ];
        for (i, r) in rows.iter().enumerate() {
            for (j, x) in r.iter().enumerate() {
                b_inv[(i, j)] = x / 4.0;
            }
        }
        let b = p.mixer_matrix();
        assert!((b * b_inv - Matrix4::identity()).norm() < 1e-14);
        assert!((b_inv * b - Matrix4::identity()).norm() < 1e-14);
        // The matrix and the written-out wrench agree.
        let w = [210.0, 250.0, 190.0, 270.0];
        let f = p.rotor_thrusts_n(&w);
        let u = b * nalgebra::Vector4::from(f);
        let (t, tau) = p.wrench_from_rotor_speeds(&w);
        assert!((u - nalgebra::Vector4::new(t, tau.x, tau.y, tau.z)).norm() < 1e-12);
    }

    /// Mirror of a state in the plane `axis = 0` (x or y), in both world and body frames.
    fn mirror_state(s: &PlantState, axis: usize) -> PlantState {
        let mut m = Vector3::repeat(1.0);
        m[axis] = -1.0;
        let mirror = |v: &Vector3<f64>| v.component_mul(&m);
        // Angular velocities are pseudovectors: ω -> det(M) M ω = -M ω.
        let pseudo = |v: &Vector3<f64>| -v.component_mul(&m);
        let qc = s.q_frd_to_ned.as_ref();
        let axis_m = pseudo(&qc.imag());
        let mut out = *s;
        out.pos_ned_m = mirror(&s.pos_ned_m);
        out.vel_ned_m_s = mirror(&s.vel_ned_m_s);
        out.q_frd_to_ned = UnitQuaternion::new_normalize(Quaternion::from_parts(qc.w, axis_m));
        out.omega_frd_rad_s = pseudo(&s.omega_frd_rad_s);
        out.cable_dir_ned = mirror(&s.cable_dir_ned);
        out.cable_omega_ned_rad_s = pseudo(&s.cable_omega_ned_rad_s);
        // Mirroring swaps rotors across the plane and CCW with CW.
        let r = s.rotor_omega_rad_s;
        out.rotor_omega_rad_s = if axis == 1 { [r[2], r[3], r[0], r[1]] } else { [r[3], r[2], r[1], r[0]] };
        out
    }

    #[test]
    fn mirrored_inputs_give_mirrored_responses() {
        let p = PlantParams::default();
        let mut s = Plant::hover_state(&p, true);
        s.cable_dir_ned = Vector3::new(0.1, 0.2, 1.0).normalize();
        s.cable_omega_ned_rad_s = Vector3::new(0.1, -0.3, 0.0);
        s.vel_ned_m_s = Vector3::new(0.5, 0.2, -0.1);
        s.omega_frd_rad_s = Vector3::new(0.05, -0.02, 0.1);
        let cmd = [0.74, 0.70, 0.69, 0.72];
        for axis in [0, 1] {
            let mut a = Plant::new(p, s).unwrap();
            let mut b = Plant::new(p, mirror_state(&s, axis)).unwrap();
            let ua = PlantInputs { speed_cmd: cmd, ..PlantInputs::default() };
            let ub = PlantInputs {
                speed_cmd: if axis == 1 {
                    [cmd[2], cmd[3], cmd[0], cmd[1]]
                } else {
                    [cmd[3], cmd[2], cmd[1], cmd[0]]
                },
                ..PlantInputs::default()
            };
            for _ in 0..2000 {
                a.step(&ua, H_S);
                b.step(&ub, H_S);
            }
            let ma = mirror_state(&a.state, axis);
            let sb = &b.state;
            assert!((ma.pos_ned_m - sb.pos_ned_m).norm() < 1e-9, "axis {axis}");
            assert!((ma.vel_ned_m_s - sb.vel_ned_m_s).norm() < 1e-9);
            assert!(ma.q_frd_to_ned.angle_to(&sb.q_frd_to_ned) < 1e-9);
            assert!((ma.omega_frd_rad_s - sb.omega_frd_rad_s).norm() < 1e-9);
            assert!((ma.cable_dir_ned - sb.cable_dir_ned).norm() < 1e-9);
            assert!((ma.cable_omega_ned_rad_s - sb.cable_omega_ned_rad_s).norm() < 1e-9);
            // The motion is not trivially symmetric on its own.
            assert!(a.state.omega_frd_rad_s.norm() > 0.1 && a.state.pos_ned_m[axis].abs() > 1e-3);
        }
    }

    // Brief I / (1.18): payload drop.
    #[test]
    fn payload_drop_keeps_velocity_and_steps_acceleration() {
        let mut plant = hover_plant(true);
        let u = exact_hold(&mut plant);
        for _ in 0..100 {
            plant.step(&u, H_S);
        }
        let before = plant.accelerations(&u);
        let v_before = plant.state.vel_ned_m_s;
        let q = plant.state.cable_dir_ned;
        let e_before = plant.energy_j();
        plant.drop_payload();
        let after = plant.accelerations(&u);
        assert_eq!(plant.state.vel_ned_m_s, v_before);
        let jump = after.accel_ned_m_s2 - before.accel_ned_m_s2;
        let expected = -before.cable_tension_n * q / 17.0;
        assert!((jump - expected).norm() < 1e-12, "{jump} vs {expected}");
        assert!((jump.z + 5.7686).abs() < 1e-3, "{jump}");
        assert_eq!(after.cable_tension_n, 0.0);
        assert!((plant.energy_j() + plant.energy_dropped_j - e_before).abs() < 1e-9);
        plant.step(&u, H_S);
        assert!((plant.state.vel_ned_m_s - v_before - after.accel_ned_m_s2 * H_S).norm() < 1e-9);
        assert!(plant.payload_pos_ned_m().is_none());
    }

    // Brief J: determinism and motor lag.
    #[test]
    fn identical_runs_are_bit_identical() {
        let run = || {
            let mut plant = hover_plant(true);
            run_forced(&mut plant, 5.0, 0.1, |_| {});
            (plant.state, plant.work_in_j, plant.energy_carried_j)
        };
        let (a, b) = (run(), run());
        assert_eq!(a.0, b.0);
        assert_eq!(a.1.to_bits(), b.1.to_bits());
        assert_eq!(a.2.to_bits(), b.2.to_bits());
    }

    #[test]
    fn motor_step_reaches_63_percent_in_tau() {
        let p = PlantParams::default();
        let mut s = Plant::hover_state(&p, true);
        s.rotor_omega_rad_s = [0.0; 4];
        let mut plant = Plant::new(p, s).unwrap();
        let u = PlantInputs { speed_cmd: [1.0; 4], ..PlantInputs::default() };
        let n = (p.tau_motor_s / H_S).round() as usize;
        for _ in 0..n {
            plant.step(&u, H_S);
        }
        let frac = plant.state.rotor_omega_rad_s[0] / p.omega_max_rad_s;
        assert!((frac - (1.0 - (-1.0_f64).exp())).abs() < 1e-12, "{frac}");
        assert!((frac - 0.632).abs() < 1e-3);
    }

    #[test]
    fn wind_drags_the_vehicle_downwind() {
        let p = PlantParams { drag_vehicle: 0.2, drag_payload: 0.05, ..PlantParams::default() };
        let mut plant = Plant::new(p, Plant::hover_state(&p, true)).unwrap();
        let mut u = exact_hold(&mut plant);
        u.wind_ned_m_s = Vector3::new(0.0, 5.0, 0.0);
        let a = plant.accelerations(&u);
        // Vehicle drag 0.2·25 = 5 N east on 17 kg; the payload's 1.25 N arrives only through the
        // cable (its effect on the vehicle is second order at this instant).
        assert!(
            a.accel_ned_m_s2.y > 0.2 && a.payload_accel_ned_m_s2.unwrap().y > 0.0,
            "{}",
            a.accel_ned_m_s2
        );
        // Moving with the wind gives no drag.
        plant.state.vel_ned_m_s = u.wind_ned_m_s;
        plant.state.cable_omega_ned_rad_s = Vector3::zeros();
        assert!(plant.accelerations(&u).accel_ned_m_s2.norm() < 1e-12);
    }

    #[test]
    fn drag_work_keeps_the_energy_balance() {
        let p = PlantParams { drag_vehicle: 0.2, drag_payload: 0.05, ..PlantParams::default() };
        let mut plant = Plant::new(p, Plant::hover_state(&p, true)).unwrap();
        let e0 = plant.energy_j();
        for k in 0..5000 {
            let mut u = forcing(&plant);
            u.wind_ned_m_s = Vector3::new(3.0, -2.0, 0.0);
            u.flow_kg_s = if k < 2500 { 0.2 } else { 0.0 };
            plant.step(&u, H_S);
        }
        let r = plant.energy_j() + plant.energy_carried_j - e0 - plant.work_in_j;
        assert!(r.abs() < 1e-6, "{r}");
        assert!(plant.state.vel_ned_m_s.x > 0.1);
    }

    #[test]
    fn inverted_thrust_is_counted_as_slack() {
        let p = PlantParams::default();
        let mut s = Plant::hover_state(&p, true);
        s.q_frd_to_ned = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let mut plant = Plant::new(p, s).unwrap();
        let u = exact_hold(&mut plant);
        assert!(plant.cable_tension_n(&u) < 0.0);
        plant.step(&u, H_S);
        assert_eq!(plant.slack_steps, 1);
    }

    #[test]
    fn non_finite_inputs_do_not_corrupt_state() {
        let mut plant = hover_plant(true);
        let good = exact_hold(&mut plant);
        let mut reference = plant.clone();
        let mut bad = good;
        bad.speed_cmd[1] = f64::NAN;
        bad.flow_kg_s = f64::INFINITY;
        bad.wind_ned_m_s.x = f64::NAN;
        for _ in 0..100 {
            plant.step(&bad, H_S);
            reference.step(&good, H_S);
        }
        assert_eq!(plant.state, reference.state);
        assert_eq!(plant.nonfinite_inputs, 300);
        let before = plant.state;
        plant.step(&good, f64::NAN);
        plant.step(&good, -1.0);
        plant.step(&good, 0.0);
        assert_eq!(plant.state, before);
        assert_eq!(plant.rejected_steps, 3);
        // A divergent step is rejected, not stored.
        plant.state.omega_frd_rad_s = Vector3::new(1e200, 1e200, 0.0);
        let before = plant.state;
        plant.step(&good, 1.0);
        assert_eq!(plant.state, before);
        assert_eq!(plant.rejected_steps, 4);
    }

    #[test]
    fn invalid_params_are_rejected_with_field_name() {
        let base = PlantParams::default();
        assert_eq!(base.validate(), Ok(()));
        type Corrupt = fn(&mut PlantParams);
        let cases: [(&str, Corrupt); 8] = [
            ("mass_vehicle_kg", |p| p.mass_vehicle_kg = -1.0),
            ("cable_m", |p| p.cable_m = 0.0),
            ("inertia_kg_m2", |p| p.inertia_kg_m2.z = 5.0),
            ("k_f", |p| p.k_f = f64::NAN),
            ("payload_kg", |p| p.payload_kg = -0.1),
            ("payload_min_kg", |p| p.payload_min_kg = 11.0),
            ("tau_motor_s", |p| p.tau_motor_s = -0.01),
            ("drag_vehicle", |p| p.drag_vehicle = -0.2),
        ];
        for (field, f) in cases {
            let mut p = base;
            f(&mut p);
            let err = p.validate().unwrap_err();
            let msg = err.to_string();
            assert!(msg.contains(field) && !msg.contains('\n'), "{msg}");
            assert!(Plant::new(p, Plant::hover_state(&base, true)).is_err());
        }
        let mut s = Plant::hover_state(&base, true);
        s.cable_dir_ned = Vector3::zeros();
        assert!(Plant::new(base, s).unwrap_err().to_string().contains("cable_dir_ned"));
    }

    #[test]
    fn swing_angles_follow_1_13_and_hold_azimuth() {
        let p = PlantParams::default();
        let mut s = Plant::hover_state(&p, true);
        let (a, b) = (0.3_f64, -2.0_f64);
        s.cable_dir_ned = Vector3::new(a.sin() * b.cos(), a.sin() * b.sin(), a.cos());
        let mut plant = Plant::new(p, s).unwrap();
        let (a1, b1) = plant.swing_angles();
        assert!((a1 - a).abs() < 1e-12 && (b1 - b).abs() < 1e-12);
        plant.state.cable_dir_ned = Vector3::z();
        plant.state.cable_omega_ned_rad_s = Vector3::zeros();
        let u = exact_hold(&mut plant);
        plant.step(&u, H_S);
        assert_eq!(plant.swing_angles(), (0.0, b));
        // Payload hangs below: z_L = z + l cos α.
        plant.state.cable_dir_ned = s.cable_dir_ned;
        let p_l = plant.payload_pos_ned_m().unwrap();
        assert!((p_l.z - plant.state.pos_ned_m.z - 0.5 * a.cos()).abs() < 1e-12);
    }
}
