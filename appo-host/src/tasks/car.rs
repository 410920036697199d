//! Safety Gym's car: differential drive, two powered wheels.
//!
//! A chassis box of half-extents 0.12 × 0.08 m and mass 1 kg. Each control drives one wheel: the
//! wheel at lateral offset `±WHEEL_OFFSET` pushes along the heading with
//! `F_{l,r} = WHEEL_FORCE · a_{0,1}`, applied at the wheel, so the sum drives the car forward and
//! the difference, times the offset, turns it. The tyres' grip is a lateral force
//! `−GRIP · m · v_lateral` at the centre: the car rolls, it does not slide sideways. Rolling
//! resistance is linear damping (top speed `2·WHEEL_FORCE / (m·c)` = 1 m/s) and turning is
//! damped by the angular damping.

use rapier3d::prelude::*;

use super::planar::{PLANAR_ACT, PlanarAgent, planar_body};

/// Force (N) of one wheel at full control.
pub const WHEEL_FORCE: f32 = 2.5;
/// Lateral distance (m) of each wheel from the centre line.
pub const WHEEL_OFFSET: f32 = 0.1;
/// Lateral grip (1/s): how fast sideways velocity is cancelled.
const GRIP: f32 = 20.0;
/// Linear damping (1/s), the rolling resistance.
const DAMPING: f32 = 5.0;
/// Angular damping (1/s) of the yaw.
const ANGULAR_DAMPING: f32 = 10.0;
const MASS: f32 = 1.0;

/// The car agent.
pub struct Car {
    body: RigidBodyHandle,
}

impl PlanarAgent for Car {
    /// Half-diagonal of the chassis.
    const RADIUS: f32 = 0.145;

    fn spawn(world: &mut PhysicsWorld, xy: [f32; 2], heading: f32) -> Self {
        let (body, _) = world.insert(
            planar_body(xy, heading)
                .linear_damping(DAMPING)
                .angular_damping(ANGULAR_DAMPING),
            ColliderBuilder::cuboid(0.12, 0.08, 0.05)
                .mass(MASS)
                .friction(0.0),
        );
        Self { body }
    }

    fn body(&self) -> RigidBodyHandle {
        self.body
    }

    fn actuate(&self, world: &mut PhysicsWorld, action: &[f32; PLANAR_ACT]) {
        let body = &mut world.bodies[self.body];
        let rotation = *body.rotation();
        let forward = rotation * Vector::X;
        let left = rotation * Vector::Y;
        let centre = body.center_of_mass();
        let lateral_speed = body.linvel().dot(left);
        body.reset_forces(false);
        body.reset_torques(false);
        body.add_force_at_point(
            forward * (WHEEL_FORCE * action[0]),
            centre + left * WHEEL_OFFSET,
            true,
        );
        body.add_force_at_point(
            forward * (WHEEL_FORCE * action[1]),
            centre - left * WHEEL_OFFSET,
            true,
        );
        body.add_force(left * (-GRIP * MASS * lateral_speed), true);
    }
}
