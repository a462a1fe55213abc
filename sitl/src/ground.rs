//! Flat ground for serve mode: the vehicle can sit, land and take off.
//!
//! The paper's experiments start in hover and have no ground; serve mode starts on the ground,
//! as a ground station expects. The contact is a constraint applied after each plant step: when
//! the vehicle's CG reaches the ground plane and is not climbing away, it rests there: position
//! on the plane, velocity and body rates zero, attitude levelled to its heading (an inelastic,
//! high-friction landing gear). The payload is assumed to hang free beneath a vehicle on the
//! ground (a stand tall enough for the cable; the tank does not touch down), so the cable is held
//! vertical and still while landed.

use nalgebra::{UnitQuaternion, Vector3};

use crate::plant::Plant;

/// The ground plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    /// Height of the ground as a NED z of the vehicle's CG at rest on its gear \[m\].
    pub z_ned_m: f64,
}

impl Ground {
    /// Apply the contact after a plant step; returns true if the vehicle rests on the ground.
    pub fn constrain(&self, plant: &mut Plant) -> bool {
        let s = &mut plant.state;
        let below = s.pos_ned_m.z >= self.z_ned_m;
        let sinking = s.vel_ned_m_s.z >= 0.0;
        if !(below && sinking) {
            return false;
        }
        s.pos_ned_m.z = self.z_ned_m;
        s.vel_ned_m_s = Vector3::zeros();
        s.omega_frd_rad_s = Vector3::zeros();
        let (_, _, yaw) = s.q_frd_to_ned.euler_angles();
        s.q_frd_to_ned = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        if s.payload_attached {
            s.cable_dir_ned = Vector3::z();
            s.cable_omega_ned_rad_s = Vector3::zeros();
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{PlantInputs, PlantParams};

    fn plant_on_ground(payload_kg: f64) -> Plant {
        let params = PlantParams { payload_kg, ..PlantParams::default() };
        let mut s = Plant::hover_state(&params, false);
        s.rotor_omega_rad_s = [0.0; 4];
        Plant::new(params, s).unwrap()
    }

    #[test]
    fn idle_vehicle_stays_on_the_ground() {
        let g = Ground { z_ned_m: 0.0 };
        let mut p = plant_on_ground(10.0);
        for _ in 0..1000 {
            p.step(&PlantInputs::default(), 1e-3);
            assert!(g.constrain(&mut p));
        }
        assert_eq!(p.state.pos_ned_m, Vector3::zeros());
    }

    #[test]
    fn thrust_above_weight_lifts_off_and_below_weight_lands_again() {
        let g = Ground { z_ned_m: 0.0 };
        let mut p = plant_on_ground(0.0);
        let w_max = p.params.omega_max_rad_s;
        let hover = p.params.hover_rotor_speed_rad_s(17.0);
        let up = PlantInputs { speed_cmd: [1.1 * hover / w_max; 4], ..PlantInputs::default() };
        for _ in 0..2000 {
            p.step(&up, 1e-3);
            g.constrain(&mut p);
        }
        assert!(p.state.pos_ned_m.z < -0.5, "climbed to {}", p.state.pos_ned_m.z);
        let down = PlantInputs { speed_cmd: [0.9 * hover / w_max; 4], ..PlantInputs::default() };
        let mut landed = false;
        for _ in 0..10_000 {
            p.step(&down, 1e-3);
            landed |= g.constrain(&mut p);
        }
        assert!(landed && p.state.pos_ned_m.z == 0.0);
    }
}
