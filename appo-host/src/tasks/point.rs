//! Safety Gym's point: a body with a forward force and a turning actuator.
//!
//! A ball of radius 0.1 m and mass 1 kg. Control 0 pushes along the heading with
//! `F = FORWARD_FORCE · a₀`; control 1 is a velocity actuator on the yaw hinge (Safety Gym's
//! `velocity` actuator in the limit of a stiff gain): `ω_z = TURN_RATE · a₁`. Floor friction is
//! the body's linear damping `c`, so the top speed is `FORWARD_FORCE / (m·c)` = 1 m/s.

use rapier3d::prelude::*;

use super::planar::{PLANAR_ACT, PlanarAgent, planar_body};

/// Forward force (N) at full control.
pub const FORWARD_FORCE: f32 = 5.0;
/// Yaw rate (rad/s) at full control.
pub const TURN_RATE: f32 = 3.0;
/// Linear damping (1/s) standing in for floor friction.
const DAMPING: f32 = 5.0;

/// The point agent.
pub struct Point {
    body: RigidBodyHandle,
}

impl PlanarAgent for Point {
    const RADIUS: f32 = 0.1;

    fn spawn(world: &mut PhysicsWorld, xy: [f32; 2], heading: f32) -> Self {
        let (body, _) = world.insert(
            planar_body(xy, heading).linear_damping(DAMPING),
            ColliderBuilder::ball(Self::RADIUS).mass(1.0).friction(0.0),
        );
        Self { body }
    }

    fn body(&self) -> RigidBodyHandle {
        self.body
    }

    fn actuate(&self, world: &mut PhysicsWorld, action: &[f32; PLANAR_ACT]) {
        let body = &mut world.bodies[self.body];
        let forward = *body.rotation() * Vector::X;
        body.reset_forces(false);
        body.add_force(forward * (FORWARD_FORCE * action[0]), true);
        body.set_angvel(Vector::new(0.0, 0.0, TURN_RATE * action[1]), true);
    }
}
