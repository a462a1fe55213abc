//! Plain gain structs, built from the parameter table once per parameter change.
//!
//! The control laws never read parameters: the core rebuilds [`Gains`] when the table's
//! generation moves and hands each law its struct. Units are converted here (deg → rad).

use nalgebra::Vector3;

use crate::att_ibks::AttGains;
use crate::cmd_filter::FilterConfig;
use crate::gp_obs::{GpConfig, GpTarget};
use crate::ibs::IbsGains;
use crate::mixer::Airframe;
use crate::params::{ParamId as P, Params};
use crate::pid::PidGains;
use crate::pos_ibks::PosIbksGains;
use crate::swing::{ShaperKind, SwingGains};
use crate::thrust_att::ThrustAttLimits;
use crate::timing::DT_S;

/// The six configurations of the paper (the attitude loop is IBKS in all of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Controller {
    /// PD on X/Y, P-PID on Z.
    Pid,
    /// PID with the SOGP disturbance observer.
    PidSogp,
    /// Integrator backstepping.
    Ibs,
    /// IBS with the SOGP.
    IbsSogp,
    /// Command-filtered incremental backstepping.
    Ibks,
    /// IBKS with the SOGP.
    IbksSogp,
}

/// The base position law of a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PositionLaw {
    /// (2.17)
    Pid,
    /// (2.19)
    Ibs,
    /// (2.10)–(2.15)
    Ibks,
}

impl Controller {
    /// All six, in `PLB_CTRL` order.
    pub const ALL: [Controller; 6] = [
        Controller::Pid,
        Controller::PidSogp,
        Controller::Ibs,
        Controller::IbsSogp,
        Controller::Ibks,
        Controller::IbksSogp,
    ];

    /// The configuration with `PLB_CTRL` value `v` (an integer 0..=5).
    pub fn from_param(v: f32) -> Option<Controller> {
        if v.is_nan() || v < 0.0 {
            return None;
        }
        Self::ALL.get(v as usize).copied()
    }

    /// Its `PLB_CTRL` value.
    pub fn param_value(self) -> f32 {
        Self::ALL.iter().position(|c| *c == self).unwrap_or(0) as f32
    }

    /// Short name, as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Controller::Pid => "pid",
            Controller::PidSogp => "pid-sogp",
            Controller::Ibs => "ibs",
            Controller::IbsSogp => "ibs-sogp",
            Controller::Ibks => "ibks",
            Controller::IbksSogp => "ibks-sogp",
        }
    }

    /// One line for listings.
    pub fn description(self) -> &'static str {
        match self {
            Controller::Pid => "PD on X/Y, P-PID on Z (paper Table 1, eq. 20-21)",
            Controller::PidSogp => "PID with the SOGP disturbance observer",
            Controller::Ibs => "integrator backstepping (eq. 30-34, corrected)",
            Controller::IbsSogp => "IBS with the SOGP",
            Controller::Ibks => "command-filtered incremental backstepping (eq. 44-46, corrected)",
            Controller::IbksSogp => "IBKS with the SOGP (the paper's proposal)",
        }
    }

    /// The configuration with this short name.
    pub fn from_name(name: &str) -> Option<Controller> {
        Self::ALL.iter().copied().find(|c| c.name() == name)
    }

    /// The base position law.
    pub fn law(self) -> PositionLaw {
        match self {
            Controller::Pid | Controller::PidSogp => PositionLaw::Pid,
            Controller::Ibs | Controller::IbsSogp => PositionLaw::Ibs,
            Controller::Ibks | Controller::IbksSogp => PositionLaw::Ibks,
        }
    }

    /// True if the SOGP observer is on.
    pub fn sogp(self) -> bool {
        matches!(self, Controller::PidSogp | Controller::IbsSogp | Controller::IbksSogp)
    }
}

/// Every gain and limit of the cascade.
#[derive(Debug, Clone, Copy)]
pub struct Gains {
    /// Which configuration flies.
    pub controller: Controller,
    /// Rotor geometry and limits.
    pub airframe: Airframe,
    /// m̂ \[kg\].
    pub mass_kg: f32,
    /// Motor model time constant for the achieved-u0 estimate \[s\].
    pub motor_tau_s: f32,
    /// Motor command delay for the u0 estimate \[periods\].
    pub motor_delay: usize,
    /// What the core does with lost and delayed samples (`PLB_NAV_PRED`).
    pub nav_pred: NavPrediction,
    /// Attitude loop.
    pub att: AttGains,
    /// Position IBKS.
    pub ibks: PosIbksGains,
    /// IBS.
    pub ibs: IbsGains,
    /// PID.
    pub pid: PidGains,
    /// Thrust/attitude conversion.
    pub thrust: ThrustAttLimits,
    /// SOGP observer.
    pub gp: GpConfig,
    /// Payload-swing observer, damping and reference shaping.
    pub swing: SwingGains,
    /// Gain per period of the attitude increment's paired low-pass (`PLB_ATT_LPF_TAU`; 1: off).
    pub att_lpf_k: f32,
}

/// What the core does with lost and delayed navigation samples (`PLB_NAV_PRED`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NavPrediction {
    /// 0: as received; a repeated (lost) sample holds the commands for its period.
    Off,
    /// 1: a lost sample is flown on the model's one-period prediction.
    Lost,
    /// 2: that, and a delayed sample is carried forward to now for the feedback.
    LostAndLate,
}

impl NavPrediction {
    /// From the parameter's value (0, 1, 2; the table's range keeps it there).
    pub fn from_param(v: f32) -> Self {
        if v >= 1.5 {
            NavPrediction::LostAndLate
        } else if v >= 0.5 {
            NavPrediction::Lost
        } else {
            NavPrediction::Off
        }
    }
}

// Not inlined: six filters (issue 10).
#[inline(never)]
fn filter(wn_rad_s: f32, zeta: f32, mag_limit: f32, rate_limit: f32) -> FilterConfig {
    FilterConfig {
        wn_rad_s,
        zeta,
        mag_limit,
        rate_limit,
        substeps: FilterConfig::substeps_for(wn_rad_s, DT_S),
    }
}

impl Gains {
    /// Build from the table. Every value is in range (the table enforces it), so this cannot fail.
    pub fn from_params(p: &Params) -> Gains {
        let deg = core::f32::consts::PI / 180.0;
        let v = |id: P| p.get(id);
        let controller = Controller::from_param(v(P::PLB_CTRL)).unwrap_or(Controller::IbksSogp);
        let airframe = Airframe {
            arm_d_m: v(P::PLB_ARM_D),
            c_m_m: v(P::PLB_CM),
            k_f: v(P::PLB_KF),
            f_min_n: v(P::PLB_FMIN),
            f_max_n: v(P::PLB_FMAX).max(v(P::PLB_FMIN)),
        };
        let mass_kg = v(P::PLB_MASS);
        // The body overshoots a rate-limited attitude command by about the command rate times the
        // rate loop's lag (≈ 1.1–1.3° at 60°/s in the SITL), so the command stops short of the
        // airframe's limit by PLB_TILT_MARGIN and the achieved tilt holds MPC_TILTMAX_AIR.
        let tilt = (v(P::MPC_TILTMAX_AIR) - v(P::PLB_TILT_MARGIN)).max(1.0) * deg;
        let (att_wn, att_z) = (v(P::PLB_ATT_WN), v(P::PLB_ATT_ZETA));
        let (rate_wn, rate_z) = (v(P::PLB_RATE_WN), v(P::PLB_RATE_ZETA));
        let rp_rate = v(P::PLB_ATT_RATE_RP) * deg;
        let rate_rp = filter(rate_wn, rate_z, v(P::PLB_RATE_MAX_RP), v(P::PLB_RACC_MAX_RP));
        let att = AttGains {
            k_eta: Vector3::new(v(P::PLB_ATT_KE_RP), v(P::PLB_ATT_KE_RP), v(P::PLB_ATT_KE_Y)),
            k_omega: Vector3::new(v(P::PLB_ATT_KW_RP), v(P::PLB_ATT_KW_RP), v(P::PLB_ATT_KW_Y)),
            inertia_kg_m2: Vector3::new(v(P::PLB_IXX), v(P::PLB_IYY), v(P::PLB_IZZ)),
            angle_cf: [
                filter(att_wn, att_z, tilt, rp_rate),
                filter(att_wn, att_z, tilt, rp_rate),
                filter(att_wn, att_z, f32::INFINITY, v(P::PLB_ATT_RATE_Y) * deg),
            ],
            rate_cf: [rate_rp, rate_rp, filter(rate_wn, rate_z, v(P::PLB_RATE_MAX_Y), v(P::PLB_RACC_MAX_Y))],
        };
        let (vel_wn, vel_z) = (v(P::PLB_VEL_WN), v(P::PLB_VEL_ZETA));
        let vel_xy = filter(vel_wn, vel_z, v(P::MPC_XY_VEL_MAX), v(P::PLB_ACC_XY_MAX));
        let ibks = PosIbksGains {
            k_p: Vector3::new(v(P::PLB_IBKS_KP_XY), v(P::PLB_IBKS_KP_XY), v(P::PLB_IBKS_KP_Z)),
            k_v: Vector3::new(v(P::PLB_IBKS_KV_XY), v(P::PLB_IBKS_KV_XY), v(P::PLB_IBKS_KV_Z)),
            gamma: v(P::PLB_IBKS_GAMMA),
            vel_cf: [vel_xy, vel_xy, filter(vel_wn, vel_z, v(P::PLB_VZ_MAX), v(P::PLB_ACC_Z_MAX))],
        };
        let ibs = IbsGains {
            k_p: Vector3::new(v(P::PLB_IBS_KP_XY), v(P::PLB_IBS_KP_XY), v(P::PLB_IBS_KP_Z)),
            k_s: Vector3::new(v(P::PLB_IBS_KS_XY), v(P::PLB_IBS_KS_XY), v(P::PLB_IBS_KS_Z)),
        };
        let pid = PidGains {
            kp_xy: v(P::PLB_PID_P_XY),
            ki_xy: v(P::PLB_PID_I_XY),
            kd_xy: v(P::PLB_PID_D_XY),
            kpo_z: v(P::PLB_PID_PO_Z),
            kp_z: v(P::PLB_PID_P_Z),
            ki_z: v(P::PLB_PID_I_Z),
            kd_z: v(P::PLB_PID_D_Z),
            i_max_xy_m_s2: v(P::PLB_PID_IMAX_XY),
            i_max_z_m_s2: v(P::PLB_PID_IMAX_Z),
            hte: v(P::PLB_PID_HTE) >= 0.5,
        };
        // (2.24): keep 10 % of the total thrust as attitude headroom.
        const THRUST_HEADROOM: f32 = 0.9;
        let thrust = ThrustAttLimits {
            mass_kg,
            tilt_max_rad: tilt,
            tan_tilt_max: libm::tanf(tilt),
            thrust_min_n: 4.0 * airframe.f_min_n,
            thrust_max_n: (THRUST_HEADROOM * 4.0 * airframe.f_max_n).max(4.0 * airframe.f_min_n),
        };
        let target = match v(P::PLB_GP_TARGET) as u8 {
            1 => GpTarget::Residual,
            2 => GpTarget::Effectiveness,
            _ if controller.law() == PositionLaw::Ibks => GpTarget::Effectiveness,
            _ => GpTarget::Residual,
        };
        let gp = GpConfig {
            target,
            length_scale: v(P::PLB_GP_LEN),
            signal_var: v(P::PLB_GP_SF2),
            noise_var: v(P::PLB_GP_SN2),
            eff_signal_var: v(P::PLB_GP_ESF2),
            eff_noise_var: v(P::PLB_GP_ESN2),
            novelty_tol: v(P::PLB_GP_EPS),
            k_xy: v(P::PLB_GP_KXY),
            y_max_m_s2: Vector3::new(v(P::PLB_GP_YMAX_XY), v(P::PLB_GP_YMAX_XY), v(P::PLB_GP_YMAX_Z)),
            eps_u_m_s2: v(P::PLB_GP_EPS_U),
            eff_span: v(P::PLB_GP_ESPAN) as usize,
        };
        let swing = SwingGains {
            damping: v(P::PLB_SW_DAMP) >= 0.5,
            shaper: ShaperKind::from_param(v(P::PLB_SW_SHAPER)),
            generator: v(P::PLB_SW_GEN) >= 0.5,
            cable_m: v(P::PLB_SW_L),
            estimate_cable: v(P::PLB_SW_L_EST) >= 0.5,
            k_angle: v(P::PLB_SW_KQ),
            k_rate: v(P::PLB_SW_KR),
            k_offset: v(P::PLB_SW_KOFF),
            drag_per_kg: v(P::PLB_SW_DRAG) / mass_kg,
            steady_ff: v(P::PLB_SW_STEADY_FF) >= 0.5,
            obs_factor: v(P::PLB_SW_OBS_K),
            acc_max_m_s2: v(P::PLB_SW_ACC_MAX),
            ref_wn_rad_s: v(P::PLB_SW_REF_WN),
            ref_vel_max_m_s: v(P::MPC_XY_VEL_MAX),
            ref_acc_max_m_s2: v(P::PLB_SW_REF_ACC),
            ref_lag_s: v(P::PLB_SW_REF_LAG),
            ref_lag_bare_s: v(P::PLB_SW_REF_LAG0),
            lead_s: v(P::PLB_SW_LEAD),
        };
        Gains {
            controller,
            airframe,
            mass_kg,
            motor_tau_s: v(P::PLB_MOT_TAU),
            motor_delay: v(P::PLB_MOT_DELAY) as usize,
            nav_pred: NavPrediction::from_param(v(P::PLB_NAV_PRED)),
            att,
            ibks,
            ibs,
            pid,
            thrust,
            gp,
            swing,
            // First order at DT_S per period (τ 0: k 1, off).
            att_lpf_k: DT_S / (v(P::PLB_ATT_LPF_TAU) + DT_S),
        }
    }
}
