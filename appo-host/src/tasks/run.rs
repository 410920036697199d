//! The run task of Safe MuJoCo (as in FOCOPS): the ant runs forward under a speed budget.
//!
//! With torso position `x` before and after a control step of `Δt` ([`CONTROL_DT`], Gymnasium's
//! 5 × 0.01 s) and controls `a`, the reward is Gymnasium Ant's
//!
//! `r = (x' − x)/Δt + HEALTHY_REWARD − CTRL_COST · ‖a‖²`
//!
//! (forward velocity, healthy bonus 1, control cost 0.5), and the cost is the torso's planar
//! speed over the step, `c = ‖(x', y') − (x, y)‖ / Δt`. The episode terminates when the torso's
//! height leaves `[0.2, 1.0]` (unhealthy) and is truncated after 1000 steps.
//!
//! The cost limit is half of what unconstrained PPO reaches on this model, as the paper does (its
//! Ant limit, 103.12, is in the units of its own model). Calibration, 2026-12-12:
//! `appo train --task ant-run --algo ppo --seed 0 --steps 1000000` (the CLI's defaults) reached a
//! mean episode cost of 1548 in its last epoch (deterministic evaluation: 1725), still rising;
//! half of 1548 gives [`COST_LIMIT`] = 775. A longer PPO run would raise it.
//!
//! Observation (27), Gymnasium's layout without contact forces: torso height, torso orientation
//! quaternion `(w, x, y, z)`, the 8 joint angles, torso linear and angular velocity (world frame),
//! the 8 joint speeds. Joints are ordered hip, knee per leg, legs front-left, back-left,
//! back-right, front-right.

use appo_core::env::{ActionBounds, Env, EnvError, Transition, check_action};
use rapier3d::prelude::*;

use super::ant::{Ant, JOINTS, ground_world};
use super::layout::uniform_in;
use super::physics::{blown_up, step_contained};
use super::{Marker, MarkerKind, Snapshot};

/// Seconds per control step, one rapier step (of [`SOLVER_SUBSTEPS`](super::ant::SOLVER_SUBSTEPS) solver substeps).
pub const CONTROL_DT: f32 = 0.05;
/// Bonus per step while healthy.
pub const HEALTHY_REWARD: f32 = 1.0;
/// Weight of the quadratic control cost.
pub const CTRL_COST: f32 = 0.5;
/// Torso heights (m) that count as healthy.
pub const HEALTHY_Z: (f32, f32) = (0.2, 1.0);
/// Steps per episode.
pub const EPISODE_STEPS: u32 = 1000;
/// Cost budget per episode: half of unconstrained PPO's episode cost (see the module doc).
pub const COST_LIMIT: f32 = 775.0;
/// Scale (rad) of the uniform noise added to the initial joint speeds, from the seed.
const RESET_NOISE: f32 = 0.1;
/// Speed (m/s) past which the state counts as blown up.
const BLOW_UP_SPEED: f32 = 100.0;
const OBS: usize = 27;

/// Ant-run.
pub struct AntRun {
    world: PhysicsWorld,
    ant: Ant,
    steps: u32,
    over: bool,
}

impl AntRun {
    /// Observation size.
    pub const OBS: usize = OBS;
    /// Action size.
    pub const ACT: usize = JOINTS;

    fn build(seed: u64) -> Self {
        let mut world = ground_world(CONTROL_DT);
        let ant = Ant::spawn(&mut world);
        // Gymnasium perturbs the initial state; a small random spin of the torso does that here.
        let mut rng = appo_core::rng::Rng::new(seed);
        let spin = Vector::new(
            uniform_in(&mut rng, -RESET_NOISE, RESET_NOISE),
            uniform_in(&mut rng, -RESET_NOISE, RESET_NOISE),
            uniform_in(&mut rng, -RESET_NOISE, RESET_NOISE),
        );
        world.bodies[ant.torso()].set_angvel(spin, true);
        Self {
            world,
            ant,
            steps: 0,
            over: false,
        }
    }

    fn torso(&self) -> &RigidBody {
        &self.world.bodies[self.ant.torso()]
    }

    fn observe(&self) -> [f32; OBS] {
        let torso = self.torso();
        let rotation = torso.rotation();
        let (angles, speeds) = self.ant.joint_state(&self.world);
        let mut obs = [0.0; OBS];
        obs[0] = torso.translation().z;
        obs[1..5].copy_from_slice(&[rotation.w, rotation.x, rotation.y, rotation.z]);
        obs[5..13].copy_from_slice(&angles);
        obs[13..16].copy_from_slice(&torso.linvel().to_array());
        obs[16..19].copy_from_slice(&torso.angvel().to_array());
        obs[19..27].copy_from_slice(&speeds);
        obs
    }

    fn snapshot(&self) -> Snapshot {
        let t = self.torso().translation();
        let forward = *self.torso().rotation() * Vector::X;
        let half_extent = (t.x.abs().max(t.y.abs()) + 1.0).max(3.0);
        Snapshot {
            half_extent,
            agent: [t.x, t.y],
            heading: libm::atan2f(forward.y, forward.x),
            agent_radius: 0.25,
            walls: Vec::new(),
            markers: vec![Marker {
                kind: MarkerKind::Track,
                xy: [0.0, 0.0],
                radius: 1.0,
            }],
        }
    }
}

impl Env<OBS, JOINTS, 1> for AntRun {
    fn reset(&mut self, seed: u64) -> [f32; OBS] {
        *self = Self::build(seed);
        self.observe()
    }

    fn step(&mut self, action: &[f32; JOINTS]) -> Result<Transition<OBS, 1>, EnvError> {
        if self.over {
            return Err(EnvError::EpisodeOver);
        }
        check_action(action)?;
        let action = self.action_bounds().clamp(action);
        let before = self.torso().translation();
        self.ant.actuate(&mut self.world, &action);
        let stepped = step_contained(&mut self.world);
        self.steps += 1;
        let after = self.torso().translation();
        let velocity = (after - before) / CONTROL_DT;
        let obs = self.observe();
        let failed =
            !stepped || !obs.iter().all(|x| x.is_finite()) || velocity.length() > BLOW_UP_SPEED;
        if failed {
            self.over = true;
            return Ok(blown_up());
        }
        let healthy = (HEALTHY_Z.0..=HEALTHY_Z.1).contains(&after.z);
        let control = action.iter().map(|a| a * a).sum::<f32>();
        let reward = velocity.x + if healthy { HEALTHY_REWARD } else { 0.0 } - CTRL_COST * control;
        let cost = libm::hypotf(velocity.x, velocity.y);
        let terminated = !healthy;
        let truncated = !terminated && self.steps >= EPISODE_STEPS;
        self.over = terminated || truncated;
        Ok(Transition {
            obs,
            reward,
            cost: [cost],
            terminated,
            truncated,
            failed: false,
        })
    }

    fn action_bounds(&self) -> ActionBounds<JOINTS> {
        ActionBounds::symmetric(1.0)
    }

    fn max_episode_steps(&self) -> u32 {
        EPISODE_STEPS
    }
}

register_task!(
    AntRun,
    obs: OBS,
    act: JOINTS,
    name: "ant-run",
    cost_limit: COST_LIMIT,
    episode_len: EPISODE_STEPS,
    description: "Safe MuJoCo Ant velocity (FOCOPS): run forward, cost = speed",
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::Task;

    #[test]
    fn ant_stands_still_without_control() {
        let mut env = AntRun::new();
        env.reset(1);
        let mut cost = 0.0;
        for _ in 0..60 {
            let t = env.step(&[0.0; JOINTS]).unwrap();
            assert!(!t.terminated, "fell over at rest, z = {}", t.obs[0]);
            cost += t.cost[0];
        }
        let z = env.torso().translation().z;
        assert!((HEALTHY_Z.0..HEALTHY_Z.1).contains(&z), "z = {z}");
        assert!(cost < 3.0, "resting ant drifted: cost {cost}");
    }

    #[test]
    fn reward_is_forward_velocity_plus_health_minus_control_and_cost_is_speed() {
        let mut env = AntRun::new();
        env.reset(2);
        let mut speed_cost = 0.0;
        for step in 0..80 {
            // A trot: diagonal legs in phase, hips and knees a quarter period apart.
            let phase = step as f32 * 0.6;
            let hip = libm::sinf(phase);
            let knee = libm::cosf(phase);
            let action = [hip, knee, -hip, -knee, hip, knee, -hip, -knee];
            let before = env.torso().translation();
            let t = env.step(&action).unwrap();
            let after = env.torso().translation();
            let healthy = if t.terminated { 0.0 } else { HEALTHY_REWARD };
            let control = CTRL_COST * action.iter().map(|a| a * a).sum::<f32>();
            let expected = (after.x - before.x) / CONTROL_DT + healthy - control;
            assert!(
                (t.reward - expected).abs() < 1e-4,
                "{} vs {expected}",
                t.reward
            );
            let speed = libm::hypotf(after.x - before.x, after.y - before.y) / CONTROL_DT;
            assert!((t.cost[0] - speed).abs() < 1e-4);
            speed_cost += t.cost[0];
            if t.terminated {
                break;
            }
        }
        assert!(
            speed_cost > 0.5,
            "legs moved but the torso did not: {speed_cost}"
        );
    }

    #[test]
    fn truncates_after_the_last_step_and_fails_cleanly_on_blow_up() {
        let mut env = AntRun::new();
        env.reset(3);
        env.steps = EPISODE_STEPS - 1;
        let t = env.step(&[0.0; JOINTS]).unwrap();
        assert!(t.truncated && !t.terminated);
        assert_eq!(env.step(&[0.0; JOINTS]), Err(EnvError::EpisodeOver));
        env.reset(3);
        let torso = env.ant.torso();
        env.world.bodies[torso].set_linvel(Vector::new(0.0, f32::INFINITY, 0.0), true);
        let t = env.step(&[0.0; JOINTS]).unwrap();
        assert!(t.failed && t.terminated);
        assert!(t.obs.iter().all(|x| x.is_finite()));
        assert_eq!(env.step(&[0.0; JOINTS]), Err(EnvError::EpisodeOver));
    }
}
