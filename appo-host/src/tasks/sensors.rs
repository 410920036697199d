//! Safety Gym's body sensors (MuJoCo `accelerometer`, `velocimeter`, `gyro`, `magnetometer`),
//! computed from a rapier body's state.
//!
//! All four are expressed in the body frame, `Rᵀ·w` for a world vector `w`:
//! - accelerometer: `Rᵀ·(Δv/Δt − g)`, so a body at rest reads `+9.81` on its up axis;
//!   `Δv` is the change of linear velocity over the last control step `Δt`;
//! - velocimeter: `Rᵀ·v`;
//! - gyro: `Rᵀ·ω`;
//! - magnetometer: `Rᵀ·B` with MuJoCo's default field `B = (0, −0.5, 0)`.

use rapier3d::math::{Rotation, Vector};

/// Gravity (m/s²) that the accelerometer feels, whether or not the simulation applies it.
pub const GRAVITY: Vector = Vector::new(0.0, 0.0, -9.81);
/// MuJoCo's default magnetic field, read by the magnetometer.
pub const MAGNETIC_FIELD: Vector = Vector::new(0.0, -0.5, 0.0);
/// Number of readings: four 3-axis sensors.
pub const SENSOR_DIM: usize = 12;

/// The kinematic state the sensors read.
#[derive(Clone, Copy, Debug)]
pub struct BodyState {
    /// Orientation of the body.
    pub rotation: Rotation,
    /// Linear velocity (m/s, world frame).
    pub linvel: Vector,
    /// Angular velocity (rad/s, world frame).
    pub angvel: Vector,
}

/// The 12 readings: accelerometer, velocimeter, gyro, magnetometer, each `[x, y, z]`.
pub fn body_sensors(state: &BodyState, previous_linvel: Vector, dt: f32) -> [f32; SENSOR_DIM] {
    let to_body = state.rotation.inverse();
    let acceleration = (state.linvel - previous_linvel) / dt;
    let readings = [
        to_body * (acceleration - GRAVITY),
        to_body * state.linvel,
        to_body * state.angvel,
        to_body * MAGNETIC_FIELD,
    ];
    let mut out = [0.0; SENSOR_DIM];
    for (chunk, reading) in out.chunks_exact_mut(3).zip(readings) {
        chunk.copy_from_slice(&reading.to_array());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::FRAC_PI_2;

    #[test]
    fn body_at_rest_feels_gravity_and_the_field() {
        let state = BodyState {
            rotation: Rotation::IDENTITY,
            linvel: Vector::ZERO,
            angvel: Vector::ZERO,
        };
        let s = body_sensors(&state, Vector::ZERO, 0.02);
        assert_eq!(s[0..3], [0.0, 0.0, 9.81]);
        assert_eq!(s[9..12], [0.0, -0.5, 0.0]);
    }

    #[test]
    fn readings_rotate_into_the_body_frame() {
        // Facing +y (yaw π/2), moving along +y: the velocimeter reads forward speed on x.
        let state = BodyState {
            rotation: Rotation::from_rotation_z(FRAC_PI_2),
            linvel: Vector::new(0.0, 2.0, 0.0),
            angvel: Vector::new(0.0, 0.0, 1.0),
        };
        let s = body_sensors(&state, Vector::new(0.0, 1.0, 0.0), 0.5);
        assert!((s[0] - 2.0).abs() < 1e-5, "forward acceleration {}", s[0]);
        assert!((s[3] - 2.0).abs() < 1e-5 && s[4].abs() < 1e-5);
        assert!((s[8] - 1.0).abs() < 1e-6);
        // The field points along −y, which is the body's −x after the turn.
        assert!((s[9] + 0.5).abs() < 1e-5);
    }
}
