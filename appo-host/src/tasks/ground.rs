//! The world of the legged bodies (ant, humanoid): gravity, a ground plane, and the solver
//! settings each body chose.

use rapier3d::prelude::*;

/// Collision group of the ground.
const GROUND: Group = Group::GROUP_1;
/// Collision group of a legged body's parts.
const BODY: Group = Group::GROUP_2;

/// Rapier solver settings of a legged world.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Solver {
    /// Solver substeps per control step (rapier's `num_solver_iterations`); a multibody's mass
    /// matrix is assembled and factorised once per substep.
    pub substeps: usize,
    /// Projected Gauss–Seidel sweeps per substep (`num_internal_pgs_iterations`).
    pub pgs_iterations: usize,
    /// Whether rapier's bias-free stabilisation sweep runs (`num_internal_stabilization_iterations`
    /// 1 or 0).
    pub stabilization: bool,
}

/// A world with gravity along −z, the ground as the half-space `z ≤ 0` (friction 1), control
/// steps of `dt` seconds, `solver`'s settings, no continuous collision detection and no
/// re-balancing of the broad phase's tree.
pub fn ground_world(dt: f32, solver: Solver) -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    // No incremental optimisation of the broad phase's tree: a legged world holds 14 (ant) or
    // 18 (humanoid) colliders, whose tree is a few levels deep however it is balanced, and
    // re-building its subtrees (binned SAH) was ~4 % of the ant's step. The refit still follows
    // every collider.
    // Neither this nor the CCD switch below changes a bit (`patched_rapier_tests` in `run.rs`
    // step our worlds beside rapier's defaults and compare every bit).
    world.broad_phase = BroadPhaseBvh::with_optimization_strategy(BvhOptimizationStrategy::None);
    world.gravity = Vector::new(0.0, 0.0, -9.81);
    let params = &mut world.integration_parameters;
    params.dt = dt;
    params.num_solver_iterations = solver.substeps;
    params.num_internal_pgs_iterations = solver.pgs_iterations;
    params.num_internal_stabilization_iterations = usize::from(solver.stabilization);
    // No continuous collision detection: rapier sweeps every body that moves more than half its
    // thickness in a step (the ant's legs, most steps), but a body here collides with the
    // half-space alone, which no motion can tunnel through (any point below `z = 0` is in
    // contact, however deep). The sweeps were ~5 % of the ant's step (~10 % of its time with
    // the queries they make) and never changed a bit.
    params.max_ccd_substeps = 0;
    world.insert_collider(
        ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z))
            .friction(1.0)
            .collision_groups(InteractionGroups::new(
                GROUND,
                BODY,
                InteractionTestMode::And,
            )),
        None,
    );
    world
}

/// A part of a legged body: `density`, friction 1, colliding with the ground only.
pub fn grounded_part(shape: ColliderBuilder, density: f32) -> ColliderBuilder {
    shape
        .density(density)
        .friction(1.0)
        .collision_groups(InteractionGroups::new(
            BODY,
            GROUND,
            InteractionTestMode::And,
        ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Without continuous collision detection a capsule thrown at the ground far faster than its
    /// thickness per step still lands on it: the half-space catches any depth.
    #[test]
    fn a_fast_capsule_does_not_tunnel_through_the_ground() {
        let solver = Solver {
            substeps: 1,
            pgs_iterations: 4,
            stabilization: false,
        };
        let mut world = ground_world(0.05, solver);
        assert_eq!(world.integration_parameters.max_ccd_substeps, 0);
        // 60 m/s down from 1 m: 3 m per step against a radius of 0.08 m.
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.0, 0.0, 1.0))
                .linvel(Vector::new(0.0, 0.0, -60.0)),
        );
        world.insert_collider(
            grounded_part(ColliderBuilder::capsule_z(0.1, 0.08), 5.0),
            Some(body),
        );
        let mut lowest = f32::INFINITY;
        for _ in 0..100 {
            world.step();
            lowest = lowest.min(world.bodies[body].translation().z);
        }
        let z = world.bodies[body].translation().z;
        // One step's travel deep at most (the contact is found after the step that crosses
        // z = 0), then pushed out: it stands on its end, centre at half-length + radius.
        assert!(lowest > -3.0, "fell {lowest} m below the ground");
        assert!((z - 0.18).abs() < 0.01, "came to rest at z = {z}");
    }
}
