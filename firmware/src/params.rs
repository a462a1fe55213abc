//! The one parameter table of the flight core.
//!
//! Every parameter is declared once, in the `params!` macro below: a PX4-style name of at most 16
//! characters (checked at compile time), its kind, unit, range, default and description. The
//! typed ids ([`ParamId`]), the table ([`PARAM_TABLE`]) that the MAVLink parameter service
//! exposes, and the range checks all come from that one declaration.
//!
//! PX4 names are used where the meaning matches (`MPC_TILTMAX_AIR`, `MPC_XY_VEL_MAX`); Plumb's
//! own start with `PLB_`. Starting values are the sheet's §2.7 gains for the 27 kg vehicle.

use crate::math::GRAVITY_M_S2;

/// How a parameter's value is interpreted (and sent over MAVLink).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// A real number.
    Float,
    /// An integer (an enumeration or a count); stored as an exact small integer in an `f32`.
    Int,
}

/// One row of the parameter table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamInfo {
    /// Name, at most 16 characters (the MAVLink `param_id` field).
    pub name: &'static str,
    /// Float or integer.
    pub kind: ParamKind,
    /// Smallest accepted value.
    pub min: f32,
    /// Largest accepted value.
    pub max: f32,
    /// Value at boot.
    pub default: f32,
    /// Changing it replaces the law in force (the controller configuration, the SOGP's
    /// settings): marked `law` in the table. The new law starts from empty integrators and
    /// filters, so the autopilot allows it only disarmed or hovering.
    pub rebuilds_law: bool,
    /// When the value may change: [`ChangeWhen::Always`] unless the row is marked `law` or
    /// `hover` ([`ChangeWhen::SteadyHover`]) or `disarmed` ([`ChangeWhen::Disarmed`]).
    pub change: ChangeWhen,
}

/// When a parameter may change (issue 11: a value that is harmless on the ground can bring the
/// vehicle down in the air). The autopilot enforces it for every source of a change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChangeWhen {
    /// Any time (mission speeds, failsafe timeouts, land-detector thresholds).
    Always,
    /// Disarmed, or armed in a steady hover (Hold, in the air, slow, fresh estimate): gains and
    /// limits of the laws in force, whose change is a step the law must absorb.
    SteadyHover,
    /// Only disarmed: the airframe and the model the laws are built on (mass, inertia, rotor
    /// constants and limits), which the controller cannot re-identify in flight.
    Disarmed,
}

/// Why a parameter could not be set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamError {
    /// No parameter has this name.
    UnknownName,
    /// No parameter has this index.
    UnknownIndex,
    /// The value is NaN or infinite.
    NotFinite,
    /// The value is outside `[min, max]`.
    OutOfRange,
    /// An integer parameter was given a fractional value.
    NotInteger,
}

/// Longest parameter name (MAVLink `param_id` is 16 bytes).
pub const PARAM_NAME_MAX: usize = 16;

macro_rules! params {
    (@law) => { false };
    (@law law) => { true };
    (@law $other:ident) => { false };
    // A row without a mark may change any time, so rows added elsewhere need no new column.
    (@when) => { ChangeWhen::Always };
    (@when law) => { ChangeWhen::SteadyHover };
    (@when hover) => { ChangeWhen::SteadyHover };
    (@when disarmed) => { ChangeWhen::Disarmed };
    ($( $(#[doc = $doc:literal])+ $name:ident : $kind:ident = $default:expr, unit $unit:literal, min $min:expr, max $max:expr $(, $law:ident)?; )+) => {
        /// Identifier of one parameter; its discriminant is its index in [`PARAM_TABLE`].
        #[allow(non_camel_case_types)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u16)]
        pub enum ParamId { $( $(#[doc = $doc])+ $name, )+ }

        impl ParamId {
            /// Every id, in table order.
            pub const ALL: &'static [ParamId] = &[ $( ParamId::$name, )+ ];
        }

        /// The parameter table, in [`ParamId`] order.
        pub const PARAM_TABLE: &[ParamInfo] = &[ $( ParamInfo {
            name: stringify!($name),
            kind: ParamKind::$kind,
            min: $min,
            max: $max,
            default: $default,
            rebuilds_law: params!(@law $($law)?),
            change: params!(@when $($law)?),
        }, )+ ];

        /// Each parameter's unit, SI or the PX4 convention for that name (e.g. `deg`), in
        /// [`ParamId`] order ([`ParamId::unit`]). Not a [`ParamInfo`] field, for the same reason
        /// as the descriptions: the firmware reads no unit, and in the table they were 1.1 KB of
        /// the M4 image (issue 10).
        pub const PARAM_UNITS: &[&str] = &[ $( $unit, )+ ];

        /// Each parameter's one-line description, in [`ParamId`] order ([`ParamId::description`]).
        /// Not a [`ParamInfo`] field: the firmware reads the table at run time, and the
        /// descriptions (~7 KB) would then come into every image with it.
        pub const PARAM_DESCRIPTIONS: &[&str] = &[ $( concat!($($doc),+), )+ ];

        // Names fit MAVLink's 16-byte param_id, and every default lies in its range.
        const _: () = { $(
            assert!(stringify!($name).len() <= PARAM_NAME_MAX, concat!("name too long: ", stringify!($name)));
            assert!($min <= $default && $default <= $max, concat!("default out of range: ", stringify!($name)));
        )+ };
    };
}

params! {
    /// Controller configuration: 0 PID, 1 PID+SOGP, 2 IBS, 3 IBS+SOGP, 4 IBKS, 5 IBKS+SOGP.
    PLB_CTRL: Int = 5.0, unit "", min 0.0, max 5.0, law;
    /// Vehicle mass the controllers assume (m_hat; the paper tunes without the payload).
    PLB_MASS: Float = 17.0, unit "kg", min 0.5, max 200.0, disarmed;
    /// Vehicle inertia about body x.
    PLB_IXX: Float = 2.2, unit "kg m^2", min 0.001, max 100.0, disarmed;
    /// Vehicle inertia about body y.
    PLB_IYY: Float = 2.2, unit "kg m^2", min 0.001, max 100.0, disarmed;
    /// Vehicle inertia about body z.
    PLB_IZZ: Float = 4.0, unit "kg m^2", min 0.001, max 100.0, disarmed;
    /// Rotor offset from the body axes, d = L_arm / sqrt(2) (quad-X).
    PLB_ARM_D: Float = 0.629, unit "m", min 0.05, max 5.0, disarmed;
    /// Rotor thrust coefficient k_f (f = k_f omega^2).
    PLB_KF: Float = 1.046e-3, unit "N s^2/rad^2", min 1e-7, max 1.0, disarmed;
    /// Rotor torque-to-thrust ratio c_m = k_m / k_f.
    PLB_CM: Float = 0.035, unit "m", min 0.001, max 0.5, disarmed;
    /// Smallest thrust of one rotor while armed (idle).
    PLB_FMIN: Float = 6.6, unit "N", min 0.0, max 1000.0, disarmed;
    /// Largest thrust of one rotor.
    PLB_FMAX: Float = 132.4, unit "N", min 0.1, max 2000.0, disarmed;
    /// Rotor speed time constant of the motor model used to estimate the achieved u0.
    PLB_MOT_TAU: Float = 0.05, unit "s", min 0.0, max 1.0, disarmed;
    /// Delay between a motor command and its effect, in control periods, for the u0 estimate.
    PLB_MOT_DELAY: Int = 0.0, unit "periods", min 0.0, max 4.0, disarmed;
    /// Navigation samples: 0 as received (a repeated one holds the commands for its period);
    /// 1 a repeated (lost) one is flown on the model's one-period prediction; 2 also carry every
    /// delayed sample forward to now by its age for the feedback (the increments keep its time).
    PLB_NAV_PRED: Int = 2.0, unit "", min 0.0, max 2.0, hover;

    /// Attitude error gain K_eta, roll and pitch.
    PLB_ATT_KE_RP: Float = 4.0, unit "1/s", min 0.1, max 50.0, hover;
    /// Attitude error gain K_eta, yaw.
    PLB_ATT_KE_Y: Float = 2.0, unit "1/s", min 0.1, max 50.0, hover;
    /// Body-rate error gain K_omega, roll and pitch.
    PLB_ATT_KW_RP: Float = 12.0, unit "1/s", min 0.1, max 200.0, hover;
    /// Body-rate error gain K_omega, yaw.
    PLB_ATT_KW_Y: Float = 6.0, unit "1/s", min 0.1, max 200.0, hover;
    /// Angle command filter natural frequency.
    PLB_ATT_WN: Float = 12.0, unit "rad/s", min 1.0, max 60.0, hover;
    /// Angle command filter damping ratio.
    PLB_ATT_ZETA: Float = 0.9, unit "", min 0.3, max 2.0, hover;
    /// Maximum tilt per axis (roll, pitch): the angle command filter's magnitude limit.
    MPC_TILTMAX_AIR: Float = 30.0, unit "deg", min 5.0, max 60.0, hover;
    /// Margin of the tilt command inside MPC_TILTMAX_AIR, for the body's overshoot of a rate-limited attitude command.
    PLB_TILT_MARGIN: Float = 1.5, unit "deg", min 0.0, max 10.0, hover;
    /// Angle command filter rate limit, roll and pitch.
    PLB_ATT_RATE_RP: Float = 60.0, unit "deg/s", min 5.0, max 720.0, hover;
    /// Angle command filter rate limit, yaw.
    PLB_ATT_RATE_Y: Float = 45.0, unit "deg/s", min 5.0, max 720.0, hover;
    /// Body-rate command filter natural frequency.
    PLB_RATE_WN: Float = 50.0, unit "rad/s", min 1.0, max 150.0, hover;
    /// Body-rate command filter damping ratio.
    PLB_RATE_ZETA: Float = 0.9, unit "", min 0.3, max 2.0, hover;
    /// Body-rate command limit, roll and pitch.
    PLB_RATE_MAX_RP: Float = 3.0, unit "rad/s", min 0.1, max 20.0, hover;
    /// Body-rate command limit, yaw.
    PLB_RATE_MAX_Y: Float = 1.0, unit "rad/s", min 0.1, max 20.0, hover;
    /// Body angular acceleration limit of the rate command filter, roll and pitch.
    PLB_RACC_MAX_RP: Float = 20.0, unit "rad/s^2", min 0.5, max 500.0, hover;
    /// Body angular acceleration limit of the rate command filter, yaw.
    PLB_RACC_MAX_Y: Float = 5.0, unit "rad/s^2", min 0.5, max 500.0, hover;
    /// Attitude IBKS: time constant of the first-order low-pass on the measured angular acceleration and, alike, on the achieved torque it is paired with (0: off; 0.016 s is a 10 Hz cutoff). Unfiltered, the differenced gyro's noise (0.7 rad/s^2 per sample with the realistic preset) jittered the motor commands by 0.14 of full speed, and the motors' lag and square law turned that into 6.6 % less thrust than commanded.
    PLB_ATT_LPF_TAU: Float = 0.016, unit "s", min 0.0, max 0.1, hover;

    /// Position IBKS position gain K_p, horizontal.
    PLB_IBKS_KP_XY: Float = 1.0, unit "1/s", min 0.05, max 20.0, hover;
    /// Position IBKS position gain K_p, vertical.
    PLB_IBKS_KP_Z: Float = 1.5, unit "1/s", min 0.05, max 20.0, hover;
    /// Position IBKS velocity gain K_v, horizontal.
    PLB_IBKS_KV_XY: Float = 2.5, unit "1/s", min 0.05, max 50.0, hover;
    /// Position IBKS velocity gain K_v, vertical.
    PLB_IBKS_KV_Z: Float = 3.0, unit "1/s", min 0.05, max 50.0, hover;
    /// Position IBKS weight Gamma of the compensated position error in the velocity step.
    PLB_IBKS_GAMMA: Float = 1.0, unit "1/s^2", min 0.0, max 20.0, hover;
    /// Velocity command filter natural frequency.
    PLB_VEL_WN: Float = 8.0, unit "rad/s", min 0.5, max 60.0, hover;
    /// Velocity command filter damping ratio.
    PLB_VEL_ZETA: Float = 1.0, unit "", min 0.3, max 2.0, hover;
    /// Horizontal velocity limit: of the X-Y reference generator (a position step is flown at
    /// up to this speed) and of the IBKS velocity command filter (PX4's default is 12).
    MPC_XY_VEL_MAX: Float = 5.0, unit "m/s", min 0.1, max 20.0, hover;
    /// Vertical velocity limit of the IBKS velocity command filter.
    PLB_VZ_MAX: Float = 3.0, unit "m/s", min 0.1, max 10.0, hover;
    /// Horizontal acceleration limit of the IBKS velocity command filter.
    PLB_ACC_XY_MAX: Float = 3.0, unit "m/s^2", min 0.1, max 20.0, hover;
    /// Vertical acceleration limit of the IBKS velocity command filter.
    PLB_ACC_Z_MAX: Float = 5.0, unit "m/s^2", min 0.1, max 20.0, hover;

    /// IBS position gain k_p, horizontal.
    PLB_IBS_KP_XY: Float = 1.0, unit "1/s", min 0.05, max 20.0, hover;
    /// IBS position gain k_p, vertical.
    PLB_IBS_KP_Z: Float = 1.5, unit "1/s", min 0.05, max 20.0, hover;
    /// IBS velocity-error gain k_s, horizontal.
    PLB_IBS_KS_XY: Float = 2.0, unit "1/s", min 0.05, max 50.0, hover;
    /// IBS velocity-error gain k_s, vertical.
    PLB_IBS_KS_Z: Float = 3.0, unit "1/s", min 0.05, max 50.0, hover;

    /// PID proportional gain K_P, horizontal (acceleration per metre).
    PLB_PID_P_XY: Float = 2.4, unit "1/s^2", min 0.0, max 50.0, hover;
    /// PID integral gain K_I, horizontal.
    PLB_PID_I_XY: Float = 0.3, unit "1/s^3", min 0.0, max 20.0, hover;
    /// PID derivative gain K_D, horizontal (on the velocity error).
    PLB_PID_D_XY: Float = 2.6, unit "1/s", min 0.0, max 50.0, hover;
    /// P-PID outer position gain K_Po, vertical (Table 1).
    PLB_PID_PO_Z: Float = 1.61057, unit "1/s", min 0.0, max 20.0, hover;
    /// P-PID inner velocity proportional gain K_Pw, vertical (Table 1).
    PLB_PID_P_Z: Float = 3.11757, unit "1/s", min 0.0, max 50.0, hover;
    /// P-PID inner velocity integral gain K_Iw, vertical (Table 1).
    PLB_PID_I_Z: Float = 0.4174, unit "1/s^2", min 0.0, max 20.0, hover;
    /// P-PID inner velocity derivative gain K_Dw, vertical (Table 1: 0).
    PLB_PID_D_Z: Float = 0.0, unit "", min 0.0, max 5.0, hover;
    /// Bound of the horizontal integral term |K_I int e| (anti-windup).
    PLB_PID_IMAX_XY: Float = 2.0, unit "m/s^2", min 0.0, max 20.0, hover;
    /// Bound of the vertical integral term (anti-windup; 1 g covers a payload as heavy as m_hat: 15 kg under 17 kg needs 0.88 g).
    PLB_PID_IMAX_Z: Float = 1.0 * GRAVITY_M_S2, unit "m/s^2", min 0.0, max 30.0, hover;
    /// P-PID's hover-thrust estimate: the mass the vehicle flies over PLB_MASS, read from the vertical acceleration its thrust gives (low-pass 0.3 s), scales the Z command, as PX4's hover-thrust estimator does. Table 1's gains alone take ~8 s per e-fold to pick up an unknown payload (15 kg: 0.36 m low 7 s after a step). 0 off (the paper's P-PID), 1 on.
    PLB_PID_HTE: Int = 1.0, unit "", min 0.0, max 1.0, hover;

    /// SOGP training target: 0 auto (effectiveness for IBKS, residual otherwise), 1 acceleration residual, 2 control effectiveness.
    PLB_GP_TARGET: Int = 0.0, unit "", min 0.0, max 2.0, law;
    /// SOGP RBF length scale, in normalised input units.
    PLB_GP_LEN: Float = 1.0, unit "", min 0.05, max 20.0, law;
    /// SOGP signal variance sigma_f^2 of the residual target.
    PLB_GP_SF2: Float = 4.0, unit "m^2/s^4", min 1e-4, max 1000.0, law;
    /// SOGP noise variance sigma_0^2 of the residual target.
    PLB_GP_SN2: Float = 1.0, unit "m^2/s^4", min 1e-6, max 100.0, law;
    /// SOGP signal variance of the effectiveness target (the deviation of zeta from nominal, eq. 52).
    PLB_GP_ESF2: Float = 0.25, unit "", min 1e-4, max 100.0, law;
    /// SOGP noise variance of the effectiveness target.
    PLB_GP_ESN2: Float = 0.05, unit "", min 1e-6, max 100.0, law;
    /// SOGP novelty tolerance epsilon_tol, relative to sigma_f^2.
    PLB_GP_EPS: Float = 0.02, unit "", min 1e-6, max 0.9, law;
    /// Horizontal gain k_xy of the residual correction (0: vertical only, see sheet 3.5).
    PLB_GP_KXY: Float = 0.4, unit "", min 0.0, max 1.0, law;
    /// Bound of the horizontal GP correction.
    PLB_GP_YMAX_XY: Float = 0.3 * GRAVITY_M_S2, unit "m/s^2", min 0.0, max 20.0, law;
    /// Bound of the vertical GP correction.
    PLB_GP_YMAX_Z: Float = 1.0 * GRAVITY_M_S2, unit "m/s^2", min 0.0, max 30.0, law;
    /// Smallest |delta u| accepted for an effectiveness sample (eq. 53 with the absolute value),
    /// the increment over the sample's span (PLB_GP_ESPAN).
    PLB_GP_EPS_U: Float = 0.1, unit "m/s^2", min 1e-4, max 10.0, law;
    /// Periods an effectiveness sample's increments span: over one, a point hold's increments
    /// answer sensor noise and bias the learned effectiveness upward (gp_obs::EFF_SPAN_MAX).
    PLB_GP_ESPAN: Int = 5.0, unit "", min 1.0, max 10.0, law;

    /// Payload-swing damping (swing-rate feedback from the IMU residual): 0 off, 1 on.
    PLB_SW_DAMP: Int = 1.0, unit "", min 0.0, max 1.0, hover;
    /// Input shaper of the X-Y reference at the cable's frequency: 0 off, 1 ZV, 2 ZVD, 3 EI.
    PLB_SW_SHAPER: Int = 2.0, unit "", min 0.0, max 3.0, hover;
    /// X-Y reference generator (speed/acceleration limits before the shaper): 0 off, 1 on.
    PLB_SW_GEN: Int = 1.0, unit "", min 0.0, max 1.0, hover;
    /// Cable length the swing observer and the shaper assume (suspension point to payload).
    PLB_SW_L: Float = 0.5, unit "m", min 0.1, max 3.0, hover;
    /// Estimate the cable length online from the swing (blended with PLB_SW_L by how much swing was seen): 0 off, 1 on.
    PLB_SW_L_EST: Int = 1.0, unit "", min 0.0, max 1.0, hover;
    /// Swing angle gain k_q: moves the vehicle toward the payload's offset.
    PLB_SW_KQ: Float = 0.6, unit "", min -1.0, max 2.0, hover;
    /// Swing rate gain k_r (twice the damping ratio given to an ideal acceleration source).
    PLB_SW_KR: Float = 0.07, unit "", min 0.0, max 4.0, hover;
    /// The vehicle's quadratic drag coefficient c (drag force -c |v_air| v_air): the swing
    /// observer takes the change of the vehicle's own drag with its speed out of the residual
    /// (in wind it reads as swing: 9 deg per m/s with 2 kg at 8 m/s). 0 off. Default: the
    /// simulated airframe's (plumb-sitl's vehicle drag in wind, sitl/src/wind.rs).
    PLB_SW_DRAG: Float = 0.2, unit "kg/m", min 0.0, max 5.0, hover;
    /// Steady-force feed-forward for IBS, the one law that cannot cancel a steady force (no
    /// integrator, no increment, no GP): the hold's steady horizontal residual (the wind's drag
    /// on the vehicle and the payload, a cable hanging off the vertical) is subtracted from
    /// its X-Y command. 0 off (the paper's IBS, 0.3 m off its point in 8 m/s), 1 on.
    PLB_SW_STEADY_FF: Int = 1.0, unit "", min 0.0, max 1.0, hover;
    /// Payload-offset gain: the X-Y reference moves toward the payload's swinging offset, times the cable length.
    PLB_SW_KOFF: Float = 0.3, unit "", min 0.0, max 2.0, hover;
    /// Swing observer poles, as a multiple of the pendulum frequency sqrt(g/L).
    PLB_SW_OBS_K: Float = 2.0, unit "", min 0.5, max 10.0, hover;
    /// Bound of the swing-damping acceleration.
    PLB_SW_ACC_MAX: Float = 3.0, unit "m/s^2", min 0.0, max 10.0, hover;
    /// Final-approach rate of the X-Y reference generator (the linear part of its square-root
    /// speed law; a step is otherwise flown in minimum time within the speed and acceleration limits).
    PLB_SW_REF_WN: Float = 3.0, unit "rad/s", min 0.2, max 10.0, hover;
    /// Acceleration limit of the X-Y reference generator (speed limit: MPC_XY_VEL_MAX).
    PLB_SW_REF_ACC: Float = 4.0, unit "m/s^2", min 0.1, max 15.0, hover;
    /// The shaped X-Y position and velocity run this far behind the shaped acceleration: the
    /// vehicle's acceleration lag (tilt dynamics), so feedback does not fight the feed-forward.
    /// Default 0.25 s = 1/PLB_ATT_KE_RP, the attitude loop's time constant.
    PLB_SW_REF_LAG: Float = 0.25, unit "s", min 0.0, max 0.5, hover;
    /// PLB_SW_REF_LAG with no payload seen: the bare vehicle's shorter acceleration lag. The lag
    /// follows the swing observer's payload gate between the two at 0.2 s per second.
    PLB_SW_REF_LAG0: Float = 0.15, unit "s", min 0.0, max 0.5, hover;
    /// The swing damper acts on the swing predicted this far ahead of the sample's age (which
    /// it always adds): the lag between its command and the force it gets. Default 0.05 s, the
    /// motors' lag PLB_MOT_TAU; 0.1 s over-corrects with 20 % dropout.
    PLB_SW_LEAD: Float = 0.05, unit "s", min 0.0, max 0.3, hover;

    /// Takeoff altitude above home when a takeoff gives none (NAV_TAKEOFF with NaN altitude).
    MIS_TAKEOFF_ALT: Float = 2.5, unit "m", min 0.5, max 500.0;
    /// RTL return altitude above home: RTL first climbs to it if lower.
    RTL_RETURN_ALT: Float = 60.0, unit "m", min 0.0, max 150.0;
    /// Half-angle of PX4's RTL cone over home: RTL climbs only to the cone's height at the
    /// vehicle's distance (at least 2 NAV_ACC_RAD, at most RTL_RETURN_ALT); 0: always
    /// RTL_RETURN_ALT.
    RTL_CONE_ANG: Int = 45.0, unit "deg", min 0.0, max 90.0;
    /// RTL comes down over home to this altitude at the mission speeds before it lands.
    RTL_DESCEND_ALT: Float = 30.0, unit "m", min 2.0, max 100.0;
    /// Geofence breach action (PX4 values): 0 none, 1 warning, 2 Hold, 3 RTL, 4 terminate
    /// (Plumb lands instead), 5 Land.
    GF_ACTION: Int = 2.0, unit "", min 0.0, max 5.0;
    /// Geofence: largest horizontal distance from home (0: off).
    GF_MAX_HOR_DIST: Float = 0.0, unit "m", min 0.0, max 10000.0;
    /// Geofence: largest height above home (0: off).
    GF_MAX_VER_DIST: Float = 0.0, unit "m", min 0.0, max 1000.0;
    /// Auto-disarm this long after landing is detected (0 or less: off).
    COM_DISARM_LAND: Float = 2.0, unit "s", min -1.0, max 20.0;
    /// Auto-disarm this long after arming if the vehicle never takes off (0 or less: off).
    COM_DISARM_PRFLT: Float = 10.0, unit "s", min -1.0, max 60.0;
    /// Offboard setpoints missing this long: leave OFFBOARD for Hold (AUTO.LOITER).
    COM_OF_LOSS_T: Float = 1.0, unit "s", min 0.1, max 60.0;
    /// Datalink loss action (no ground-station heartbeat for COM_DL_LOSS_T, armed and in the air): 0 disabled, 1 Hold, 2 Return, 3 Land. PX4's default is 0, with RC as the pilot's link; Plumb has no RC receiver, so the ground station is the operator's only link and the default is PX4's RC-loss default, Return (PX4's SITL enables it too).
    NAV_DLL_ACT: Int = 2.0, unit "", min 0.0, max 3.0;
    /// Datalink loss: no ground-station (MAV_TYPE_GCS) heartbeat this long, in simulated time on the SITL.
    COM_DL_LOSS_T: Int = 10.0, unit "s", min 5.0, max 300.0;
    /// Modes the datalink loss action spares (bitmask): 1 Mission, 2 Hold, 4 Offboard.
    COM_DLL_EXCEPT: Int = 0.0, unit "", min 0.0, max 7.0;
    /// MAVLink 2 signing policy (PX4 1.15-1.17's name and values): 0 off, 1 required on every link but the board's trusted link (PX4: except USB; the SITL's API link unless --signing-trusted-link says gcs), 2 required on every link. On without a key, nothing but the unsigned allowlist passes (fails closed). While on, only a signed PARAM_SET changes it.
    MAV_SIGN_CFG: Int = 0.0, unit "", min 0.0, max 2.0, disarmed;
    /// Battery low level (remaining fraction): a warning.
    BAT_LOW_THR: Float = 0.15, unit "", min 0.12, max 0.5;
    /// Battery critical level (remaining fraction): COM_LOW_BAT_ACT acts.
    BAT_CRIT_THR: Float = 0.07, unit "", min 0.05, max 0.5;
    /// Battery emergency level (remaining fraction): COM_LOW_BAT_ACT acts again.
    BAT_EMERGEN_THR: Float = 0.05, unit "", min 0.03, max 0.5;
    /// Battery failsafe: 0 warnings only, 1 Return, 2 Land at critical, 3 Return at critical and Land at emergency. PX4's default is 0 (a pilot acts on the warning); Plumb has no RC pilot, so 3.
    COM_LOW_BAT_ACT: Int = 3.0, unit "", min 0.0, max 3.0;
    /// Attitude tilt above which arming is refused.
    PLB_ARM_TILT: Float = 15.0, unit "deg", min 1.0, max 90.0;
    /// Horizontal cruise speed of missions, RTL and reposition (capped at MPC_XY_VEL_MAX).
    MPC_XY_CRUISE: Float = 2.0, unit "m/s", min 0.1, max 20.0;
    /// Climb speed in auto modes.
    MPC_Z_V_AUTO_UP: Float = 1.5, unit "m/s", min 0.1, max 10.0;
    /// Descent speed in auto modes (above MPC_LAND_ALT1 when landing).
    MPC_Z_V_AUTO_DN: Float = 1.0, unit "m/s", min 0.1, max 10.0;
    /// Climb speed of a takeoff.
    MPC_TKO_SPEED: Float = 1.5, unit "m/s", min 0.1, max 10.0;
    /// Descent speed of a landing below MPC_LAND_ALT2.
    MPC_LAND_SPEED: Float = 0.7, unit "m/s", min 0.1, max 5.0;
    /// Landing: above this altitude descend at MPC_Z_V_AUTO_DN, blending down to MPC_LAND_ALT2.
    MPC_LAND_ALT1: Float = 10.0, unit "m", min 0.0, max 122.0;
    /// Landing: below this altitude descend at MPC_LAND_SPEED.
    MPC_LAND_ALT2: Float = 5.0, unit "m", min 0.0, max 122.0;
    /// Horizontal acceleration of the navigator's path (kept low for the slung payload).
    MPC_ACC_HOR: Float = 1.0, unit "m/s^2", min 0.1, max 15.0;
    /// Upward acceleration of the navigator's path.
    MPC_ACC_UP_MAX: Float = 1.0, unit "m/s^2", min 0.1, max 15.0;
    /// Downward acceleration of the navigator's path.
    MPC_ACC_DOWN_MAX: Float = 1.0, unit "m/s^2", min 0.1, max 15.0;
    /// Natural frequency of the navigator's setpoint filter (damping 1); its lag is 2/wn seconds.
    PLB_NAV_WN: Float = 2.0, unit "rad/s", min 0.2, max 10.0, hover;
    /// The sprayer's servo output: a mission DO_SET_SERVO on this servo number (PX4 counts MAIN
    /// 1-8, AUX from 9) switches the spray, on above 1500 us; any other servo is refused.
    PLB_SPRAY_SERVO: Int = 9.0, unit "", min 1.0, max 16.0;
    /// The sprayer's actuator set (PX4's "Peripheral via Actuator Set N"): a mission
    /// DO_SET_ACTUATOR's paramN switches the spray, on above 0.5, NaN leaves it as it is.
    PLB_SPRAY_ACT: Int = 1.0, unit "", min 1.0, max 4.0;
    /// Default horizontal acceptance radius of a waypoint.
    NAV_ACC_RAD: Float = 2.0, unit "m", min 0.05, max 200.0;
    /// Vertical acceptance of a waypoint, takeoff or altitude.
    NAV_MC_ALT_RAD: Float = 0.8, unit "m", min 0.05, max 10.0;
    /// Land detector: largest vertical speed on the ground.
    LNDMC_Z_VEL_MAX: Float = 0.25, unit "m/s", min 0.05, max 2.0;
    /// Land detector: largest horizontal speed on the ground.
    LNDMC_XY_VEL_MAX: Float = 1.5, unit "m/s", min 0.1, max 5.0;
    /// Land detector: low thrust, as a fraction of the hover thrust of PLB_MASS.
    LNDMC_LOW_T_THR: Float = 0.3, unit "", min 0.05, max 0.9, hover;
    /// Land detector: how long the ground evidence must last before landing is declared.
    LNDMC_TRIG_TIME: Float = 1.0, unit "s", min 0.1, max 10.0;
}

/// Number of parameters.
pub const PARAM_COUNT: usize = PARAM_TABLE.len();

impl ParamId {
    /// The id at `index` in the table.
    pub fn from_index(index: usize) -> Option<ParamId> {
        ParamId::ALL.get(index).copied()
    }

    /// The id named `name` (exact match).
    pub fn from_name(name: &str) -> Option<ParamId> {
        ParamId::ALL.iter().copied().find(|id| id.info().name == name)
    }

    /// Index in the table.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Unit, SI or the PX4 convention for that name (e.g. `deg`; host tools, as the description).
    pub fn unit(self) -> &'static str {
        PARAM_UNITS.get(self as usize).copied().unwrap_or("")
    }

    /// One-line description (host tools; an image that never calls it holds none of them).
    pub fn description(self) -> &'static str {
        PARAM_DESCRIPTIONS.get(self as usize).copied().unwrap_or("")
    }

    /// The table row.
    pub fn info(self) -> &'static ParamInfo {
        // ALL and PARAM_TABLE are generated from the same list, so every id has a row.
        #[allow(clippy::indexing_slicing)]
        &PARAM_TABLE[self as usize]
    }
}

impl ParamInfo {
    /// Check `value` against this row.
    pub fn check(&self, value: f32) -> Result<(), ParamError> {
        if !value.is_finite() {
            return Err(ParamError::NotFinite);
        }
        if value < self.min || value > self.max {
            return Err(ParamError::OutOfRange);
        }
        if self.kind == ParamKind::Int && libm::roundf(value) != value {
            return Err(ParamError::NotInteger);
        }
        Ok(())
    }
}

/// The current values of every parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    values: [f32; PARAM_COUNT],
    generation: u32,
}

impl Default for Params {
    fn default() -> Self {
        Self::new()
    }
}

impl Params {
    /// Every parameter at its default.
    pub fn new() -> Self {
        let mut values = [0.0; PARAM_COUNT];
        for (v, info) in values.iter_mut().zip(PARAM_TABLE) {
            *v = info.default;
        }
        Self { values, generation: 0 }
    }

    /// The value of `id`.
    pub fn get(&self, id: ParamId) -> f32 {
        self.values.get(id.index()).copied().unwrap_or(id.info().default)
    }

    /// Set `id` to `value` if the table allows it; on error the old value stays.
    pub fn set(&mut self, id: ParamId, value: f32) -> Result<(), ParamError> {
        id.info().check(value)?;
        let slot = self.values.get_mut(id.index()).ok_or(ParamError::UnknownIndex)?;
        if *slot != value {
            *slot = value;
            self.generation = self.generation.wrapping_add(1);
        }
        Ok(())
    }

    /// Set the parameter named `name`.
    pub fn set_by_name(&mut self, name: &str, value: f32) -> Result<ParamId, ParamError> {
        let id = ParamId::from_name(name).ok_or(ParamError::UnknownName)?;
        self.set(id, value).map(|()| id)
    }

    /// Counts every change; the core rebuilds its gain structs when it moves.
    pub fn generation(&self) -> u32 {
        self.generation
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_row_is_consistent() {
        assert_eq!(PARAM_TABLE.len(), ParamId::ALL.len());
        for (i, info) in PARAM_TABLE.iter().enumerate() {
            assert!(info.name.len() <= PARAM_NAME_MAX, "{}", info.name);
            assert!(info.name.is_ascii());
            assert!(info.min <= info.default && info.default <= info.max, "{}", info.name);
            assert!(ParamId::from_index(i).is_some_and(|id| !id.description().is_empty()));
            assert_eq!(ParamId::from_index(i).map(|id| id.info().name), Some(info.name));
            assert_eq!(ParamId::from_name(info.name).map(ParamId::index), Some(i));
        }
        let mut names: [&str; PARAM_COUNT] = [""; PARAM_COUNT];
        for (n, info) in names.iter_mut().zip(PARAM_TABLE) {
            *n = info.name;
        }
        names.sort_unstable();
        assert!(names.windows(2).all(|w| w[0] != w[1]), "duplicate names");
    }

    #[test]
    fn out_of_range_and_non_finite_values_are_refused_and_keep_the_old_value() {
        let mut p = Params::new();
        let id = ParamId::MPC_TILTMAX_AIR;
        assert_eq!(p.set(id, 90.0), Err(ParamError::OutOfRange));
        assert_eq!(p.set(id, f32::NAN), Err(ParamError::NotFinite));
        assert_eq!(p.set(id, f32::INFINITY), Err(ParamError::NotFinite));
        assert_eq!(p.get(id), 30.0);
        assert_eq!(p.generation(), 0);
        assert_eq!(p.set(id, 25.0), Ok(()));
        assert_eq!(p.get(id), 25.0);
        assert_eq!(p.generation(), 1);
    }

    #[test]
    fn integer_parameters_refuse_fractions_and_unknown_names_are_reported() {
        let mut p = Params::new();
        assert_eq!(p.set(ParamId::PLB_CTRL, 2.5), Err(ParamError::NotInteger));
        assert_eq!(p.set(ParamId::PLB_CTRL, 6.0), Err(ParamError::OutOfRange));
        assert_eq!(p.set_by_name("PLB_CTRL", 2.0), Ok(ParamId::PLB_CTRL));
        assert_eq!(p.set_by_name("NO_SUCH_PARAM", 1.0), Err(ParamError::UnknownName));
    }

    #[test]
    fn airframe_and_model_parameters_change_only_disarmed_and_law_ones_in_a_steady_hover() {
        const AIRFRAME: [&str; 11] = [
            "PLB_MASS",
            "PLB_IXX",
            "PLB_IYY",
            "PLB_IZZ",
            "PLB_ARM_D",
            "PLB_KF",
            "PLB_CM",
            "PLB_FMIN",
            "PLB_FMAX",
            "PLB_MOT_TAU",
            "PLB_MOT_DELAY",
        ];
        for info in PARAM_TABLE {
            if AIRFRAME.contains(&info.name) {
                assert_eq!(info.change, ChangeWhen::Disarmed, "{}", info.name);
            } else if info.rebuilds_law {
                assert_eq!(info.change, ChangeWhen::SteadyHover, "{}", info.name);
            }
        }
        assert_eq!(ParamId::MIS_TAKEOFF_ALT.info().change, ChangeWhen::Always);
        assert_eq!(ParamId::PLB_ATT_WN.info().change, ChangeWhen::SteadyHover);
    }

    #[test]
    fn the_controller_and_the_gp_settings_are_the_parameters_that_rebuild_the_law() {
        for info in PARAM_TABLE {
            let expected = info.name == "PLB_CTRL" || info.name.starts_with("PLB_GP_");
            assert_eq!(info.rebuilds_law, expected, "{}", info.name);
        }
    }
}
