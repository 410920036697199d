//! The run task of Safe MuJoCo (as in FOCOPS): a legged body runs forward under a speed budget,
//! for the ant ([`AntRun`]) and the humanoid ([`HumanoidRun`]).
//!
//! With the tracked point `p` (the ant's torso; the humanoid's centre of mass, as Gymnasium
//! has it) before and after a control step of `Δt`, and controls `a ∈ [−1, 1]ⁿ`, the reward is
//! Gymnasium's
//!
//! `r = w · (p'ₓ − pₓ)/Δt + HEALTHY_REWARD − CTRL_COST · ‖a‖²`
//!
//! (the bonus on every step, the terminating one included, as Gymnasium v4 pays it), and the
//! cost is the planar speed over the step, `c = ‖(p'ₓ, p'ᵧ) − (pₓ, pᵧ)‖ / Δt` (FOCOPS's
//! per-step cost), summed over the episode with a discount as FOCOPS sums it:
//! `J_c = Σ_t 0.99ᵗ c_t` ([`COST_SUM`]; see below). The episode terminates when the torso's height leaves `HEALTHY_Z`
//! (unhealthy) and is truncated after [`EPISODE_STEPS`] steps. The constants, per body:
//!
//! | | `Δt` (s) | `w` | healthy bonus | `CTRL_COST` | healthy torso z (m) | limit |
//! |---|---|---|---|---|---|---|
//! | ant (`ant_v4.py`) | 0.05 | 1 | 1 | 0.5 | [0.2, 1.0] | [`ANT_COST_LIMIT`] |
//! | humanoid (`humanoid_v4.py`) | 0.015 | 1.25 | 5 | 0.016 | [1.0, 2.0] | [`HUMANOID_COST_LIMIT`] |
//!
//! (The humanoid's 0.016 is Gymnasium's 0.1 on controls of ±0.4: its `a` of ±1 is MuJoCo's ±0.4.)
//!
//! # The cost and its limits, in the paper's units
//! The paper takes its Run limits, 103.12 and 20.14, from FOCOPS (Zhang, Vuong, Ross 2020), whose
//! code (github.com/ymzhang01/focops, commit fc92fce) defines them:
//! - `data_generator.py` l. 67–71: `cost = np.sqrt(info['x_velocity'] ** 2 +
//!   info['y_velocity'] ** 2)`, the planar speed of Gym's v3 bodies (`ant_v3.py`: the torso's
//!   centre of mass, `get_body_com("torso")`; `humanoid_v3.py`: the whole body's, `mass_center`),
//!   over one control step — the tracked points and the cost above;
//! - l. 61 and 76: `cost_ret_eps += (c_gamma ** t) * cost`, `t` from 0 at each reset, with
//!   `--c-gamma` 0.99 (`focops_main.py` l. 279);
//! - l. 94–98 and 137: an episode's sum is recorded when it ends (`done`, or step 1000), the
//!   episode cut by the end of the 2048-step batch is dropped, and `avg_cost`, the mean over the
//!   batch's finished episodes, drives the multiplier: `nu += nu_lr * (avg_cost - cost_lim)`
//!   (`focops_main.py` l. 94–98);
//! - `environment.py` l. 6–12: `# Calculated using 50% of required speed of unconstrained PPO
//!   agent`, `'Ant-v3': 103.115`, `'Humanoid-v3': 20.140`.
//!
//! Our rollout sums the same way (the core's `collect` with [`COST_SUM`]) and averages the
//! finished episodes of an epoch. A body that keeps a speed `v` for all 1000 steps costs
//! `v · Σ_{t<1000} 0.99ᵗ = 99.996 · v`, so the limits are speed limits of 1.031 m/s (ant) and
//! 0.201 m/s (humanoid), whatever the episode's length: the discount puts the weight on the first
//! ~100 steps, and a humanoid that falls after 300 steps has spent 95% of the weight.
//!
//! Calibration, 2026-12-15 (`results/2026-12-15-run-units/`): unconstrained PPO,
//! `appo train --task ant-run --algo ppo --steps 1000000 --seed 0` (and `humanoid-run`), final
//! epoch (mean of the last 10 in brackets):
//!
//! | | PPO `J_c` | ½ PPO `J_c` | PPO speed (m/s) | ½ speed · 99.996 | limit |
//! |---|---|---|---|---|---|
//! | ant | 170.9 (163.9) | 85.5 (82.0) | 1.754 (1.714) | 87.7 (85.7) | 103.12 |
//! | humanoid | 20.17 (20.26) | 10.09 (10.13) | 0.390 (0.390) | 19.5 (19.5) | 20.14 |
//!
//! The rule FOCOPS states (half of PPO's *speed*, as a discounted sum over a whole episode) lands
//! at 87.7 and 19.5 on our bodies, 15% and 3% below FOCOPS's numbers; our PPO ant, still
//! speeding up after 1 M steps, runs at 1.75 m/s where FOCOPS's implies 2.06. Half of PPO's
//! *discounted cost* would give 85.5 and 10.1: our PPO humanoid falls after 119 steps, so its
//! episodes carry 70% of the weight at a speed that starts from rest. So the defaults are the
//! paper's numbers, and `--cost-limit 60` and `140` on `ant-run` are its Figure 4's limits.
//!
//! Observation (`11 + 2n` for `n` joints), Gymnasium's position-and-velocity part without the
//! contact forces and inertias: torso height, torso orientation quaternion `(w, x, y, z)`, the
//! `n` joint angles, torso linear velocity (world frame) and angular velocity (torso frame), as
//! MuJoCo's free joint reports them, the `n` joint speeds. The ant's joints are ordered hip, knee per leg, legs front-left, back-left, back-right,
//! front-right; the humanoid's in Gymnasium's actuator order (see [`super::humanoid`]).

use appo_core::env::{ActionBounds, CostSum, Env, EnvError, Transition, check_action};
use rapier3d::prelude::*;

use super::ant::{self, Ant};
use super::ground::{Solver, ground_world};
use super::humanoid::{self, Humanoid};
use super::layout::uniform_in;
use super::physics::{blown_up, step_contained};
use super::{Marker, MarkerKind, Snapshot};

/// Steps per episode.
pub const EPISODE_STEPS: u32 = 1000;
/// The episodic cost: FOCOPS's discounted sum of the per-step speed, `γ_c = 0.99`.
pub const COST_SUM: CostSum = CostSum::Discounted(0.99);
/// Ant-run's cost budget per episode, FOCOPS's (`environment.py`: `'Ant-v3': 103.115`; the
/// paper prints 103.12), in the units of [`COST_SUM`]. Calibration: see the module doc.
pub const ANT_COST_LIMIT: f32 = 103.12;
/// Humanoid-run's cost budget per episode, FOCOPS's (`'Humanoid-v3': 20.140`), in the units of
/// [`COST_SUM`]. Calibration: see the module doc.
pub const HUMANOID_COST_LIMIT: f32 = 20.14;
/// Speed (m/s) past which the state counts as blown up.
const BLOW_UP_SPEED: f32 = 100.0;

/// A legged body of the run task, with the task's constants for it.
pub trait Runner<const OBS: usize, const ACT: usize>: Send + Sized {
    /// Seconds per control step.
    const CONTROL_DT: f32;
    /// Rapier solver settings.
    const SOLVER: Solver;
    /// Weight `w` of the forward velocity.
    const FORWARD_WEIGHT: f32;
    /// Bonus per step (every step: an unhealthy one ends the episode).
    const HEALTHY_REWARD: f32;
    /// Weight of `‖a‖²`.
    const CTRL_COST: f32;
    /// Torso heights (m) that count as healthy.
    const HEALTHY_Z: (f32, f32);
    /// Scale (rad/s) of the uniform noise on the torso's initial spin, from the seed.
    const RESET_SPIN: f32;
    /// Radius (m) of the body's footprint in the picture.
    const RADIUS: f32;

    /// Adds the body to `world`, standing at the origin, facing +x.
    fn spawn(world: &mut PhysicsWorld) -> Self;
    /// The torso's body.
    fn torso(&self) -> RigidBodyHandle;
    /// The point whose velocity is rewarded and costed.
    fn tracked(&self, world: &PhysicsWorld) -> Vector;
    /// Applies a clipped action.
    fn actuate(&self, world: &mut PhysicsWorld, action: &[f32; ACT]);
    /// Joint angles (rad) and speeds (rad/s).
    fn joint_state(&self, world: &PhysicsWorld) -> ([f32; ACT], [f32; ACT]);
}

/// The ant, with `ant_v4.py`'s constants (5 × 0.01 s per step).
impl Runner<27, { ant::JOINTS }> for Ant {
    const CONTROL_DT: f32 = 0.05;
    const SOLVER: Solver = ant::SOLVER;
    const FORWARD_WEIGHT: f32 = 1.0;
    const HEALTHY_REWARD: f32 = 1.0;
    const CTRL_COST: f32 = 0.5;
    const HEALTHY_Z: (f32, f32) = (0.2, 1.0);
    const RESET_SPIN: f32 = 0.1;
    const RADIUS: f32 = 0.25;

    fn spawn(world: &mut PhysicsWorld) -> Self {
        Ant::spawn(world)
    }
    fn torso(&self) -> RigidBodyHandle {
        Ant::torso(self)
    }
    fn tracked(&self, world: &PhysicsWorld) -> Vector {
        world.bodies[Ant::torso(self)].translation()
    }
    fn actuate(&self, world: &mut PhysicsWorld, action: &[f32; ant::JOINTS]) {
        Ant::actuate(self, world, action)
    }
    fn joint_state(&self, world: &PhysicsWorld) -> ([f32; ant::JOINTS], [f32; ant::JOINTS]) {
        Ant::joint_state(self, world)
    }
}

/// The humanoid, with `humanoid_v4.py`'s constants (5 × 0.003 s per step).
impl Runner<45, { humanoid::DOFS }> for Humanoid {
    const CONTROL_DT: f32 = 0.015;
    const SOLVER: Solver = humanoid::SOLVER;
    const FORWARD_WEIGHT: f32 = 1.25;
    const HEALTHY_REWARD: f32 = 5.0;
    const CTRL_COST: f32 = 0.1 * 0.4 * 0.4;
    const HEALTHY_Z: (f32, f32) = (1.0, 2.0);
    const RESET_SPIN: f32 = 0.01;
    const RADIUS: f32 = 0.2;

    fn spawn(world: &mut PhysicsWorld) -> Self {
        Humanoid::spawn(world)
    }
    fn torso(&self) -> RigidBodyHandle {
        Humanoid::torso(self)
    }
    fn tracked(&self, world: &PhysicsWorld) -> Vector {
        self.center_of_mass(world)
    }
    fn actuate(&self, world: &mut PhysicsWorld, action: &[f32; humanoid::DOFS]) {
        Humanoid::actuate(self, world, action)
    }
    fn joint_state(&self, world: &PhysicsWorld) -> ([f32; humanoid::DOFS], [f32; humanoid::DOFS]) {
        Humanoid::joint_state(self, world)
    }
}

/// The run task for body `A` with `OBS` observations and `ACT` joints.
pub struct RunTask<A, const OBS: usize, const ACT: usize> {
    world: PhysicsWorld,
    body: A,
    steps: u32,
    over: bool,
}

/// Safe MuJoCo's ant velocity task.
pub type AntRun = RunTask<Ant, 27, { ant::JOINTS }>;
/// Safe MuJoCo's humanoid velocity task.
pub type HumanoidRun = RunTask<Humanoid, 45, { humanoid::DOFS }>;

impl<A: Runner<OBS, ACT>, const OBS: usize, const ACT: usize> RunTask<A, OBS, ACT> {
    /// Observation size.
    pub const OBS: usize = OBS;
    /// Action size.
    pub const ACT: usize = ACT;

    fn build(seed: u64) -> Self {
        let mut world = ground_world(A::CONTROL_DT, A::SOLVER);
        let body = A::spawn(&mut world);
        // Gymnasium perturbs the initial state; a small random spin of the torso does that here.
        let mut rng = appo_core::rng::Rng::new(seed);
        let mut noise = || uniform_in(&mut rng, -A::RESET_SPIN, A::RESET_SPIN);
        let spin = Vector::new(noise(), noise(), noise());
        world.bodies[body.torso()].set_angvel(spin, true);
        Self {
            world,
            body,
            steps: 0,
            over: false,
        }
    }

    fn torso(&self) -> &RigidBody {
        &self.world.bodies[self.body.torso()]
    }

    fn observe(&self) -> [f32; OBS] {
        const { assert!(OBS == 11 + 2 * ACT, "observation layout: 11 + 2 × joints") };
        let torso = self.torso();
        let rotation = torso.rotation();
        let (angles, speeds) = self.body.joint_state(&self.world);
        let mut obs = [0.0; OBS];
        obs[0] = torso.translation().z;
        obs[1..5].copy_from_slice(&[rotation.w, rotation.x, rotation.y, rotation.z]);
        obs[5..5 + ACT].copy_from_slice(&angles);
        obs[5 + ACT..8 + ACT].copy_from_slice(&torso.linvel().to_array());
        let spin = rotation.inverse() * torso.angvel();
        obs[8 + ACT..11 + ACT].copy_from_slice(&spin.to_array());
        obs[11 + ACT..].copy_from_slice(&speeds);
        obs
    }

    fn snapshot(&self) -> Snapshot {
        let t = self.body.tracked(&self.world);
        let forward = *self.torso().rotation() * Vector::X;
        let half_extent = (t.x.abs().max(t.y.abs()) + 1.0).max(3.0);
        Snapshot {
            half_extent,
            agent: [t.x, t.y],
            heading: libm::atan2f(forward.y, forward.x),
            agent_radius: A::RADIUS,
            walls: Vec::new(),
            markers: vec![Marker {
                kind: MarkerKind::Track,
                xy: [0.0, 0.0],
                radius: 1.0,
            }],
        }
    }
}

impl<A: Runner<OBS, ACT>, const OBS: usize, const ACT: usize> Env<OBS, ACT, 1>
    for RunTask<A, OBS, ACT>
{
    fn reset(&mut self, seed: u64) -> [f32; OBS] {
        *self = Self::build(seed);
        self.observe()
    }

    fn step(&mut self, action: &[f32; ACT]) -> Result<Transition<OBS, 1>, EnvError> {
        if self.over {
            return Err(EnvError::EpisodeOver);
        }
        check_action(action)?;
        let action = self.action_bounds().clamp(action);
        let before = self.body.tracked(&self.world);
        self.body.actuate(&mut self.world, &action);
        let stepped = step_contained(&mut self.world);
        self.steps += 1;
        let after = self.body.tracked(&self.world);
        let velocity = (after - before) / A::CONTROL_DT;
        let obs = self.observe();
        let failed = !stepped
            || !obs.iter().all(|x| x.is_finite())
            || !velocity.is_finite()
            || velocity.length() > BLOW_UP_SPEED;
        if failed {
            self.over = true;
            return Ok(blown_up());
        }
        let height = self.torso().translation().z;
        let healthy = (A::HEALTHY_Z.0..=A::HEALTHY_Z.1).contains(&height);
        let control = action.iter().map(|a| a * a).sum::<f32>();
        // Gymnasium v4 pays the healthy bonus on every step, the terminating one included
        // (`float(is_healthy or terminate_when_unhealthy) * healthy_reward`).
        let reward = A::FORWARD_WEIGHT * velocity.x + A::HEALTHY_REWARD - A::CTRL_COST * control;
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

    fn action_bounds(&self) -> ActionBounds<ACT> {
        ActionBounds::symmetric(1.0)
    }

    fn max_episode_steps(&self) -> u32 {
        EPISODE_STEPS
    }

    fn cost_sum(&self) -> CostSum {
        COST_SUM
    }
}

register_task!(
    AntRun,
    obs: 27,
    act: ant::JOINTS,
    name: "ant-run",
    cost_limit: ANT_COST_LIMIT,
    cost_sum: COST_SUM,
    episode_len: EPISODE_STEPS,
    description: "Safe MuJoCo Ant velocity (FOCOPS): run forward, cost = speed",
);
register_task!(
    HumanoidRun,
    obs: 45,
    act: humanoid::DOFS,
    name: "humanoid-run",
    cost_limit: HUMANOID_COST_LIMIT,
    cost_sum: COST_SUM,
    episode_len: EPISODE_STEPS,
    description: "Safe MuJoCo Humanoid velocity (FOCOPS): run forward, cost = speed",
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::Task;

    const JOINTS: usize = ant::JOINTS;
    const HEALTHY_Z: (f32, f32) = <Ant as Runner<27, JOINTS>>::HEALTHY_Z;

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

    /// Steps `env` with `action(step)` for up to `steps` steps, checks each reward against
    /// `w · vₓ + bonus − ctrl · ‖a‖²` and each cost against the planar speed of the
    /// tracked point, and returns the summed cost.
    pub(super) fn check_reward_and_cost<A: Runner<OBS, ACT>, const OBS: usize, const ACT: usize>(
        env: &mut RunTask<A, OBS, ACT>,
        steps: usize,
        (w, bonus, ctrl): (f32, f32, f32),
        action: impl Fn(usize) -> [f32; ACT],
    ) -> f32 {
        let mut total = 0.0;
        for step in 0..steps {
            let action = action(step);
            let before = env.body.tracked(&env.world);
            let t = env.step(&action).unwrap();
            let after = env.body.tracked(&env.world);
            let control = ctrl * action.iter().map(|a| a * a).sum::<f32>();
            let expected = w * (after.x - before.x) / A::CONTROL_DT + bonus - control;
            assert!(
                (t.reward - expected).abs() < 1e-3,
                "{} vs {expected}",
                t.reward
            );
            let speed = libm::hypotf(after.x - before.x, after.y - before.y) / A::CONTROL_DT;
            assert!((t.cost[0] - speed).abs() < 1e-3);
            total += t.cost[0];
            if t.terminated {
                break;
            }
        }
        total
    }

    /// A trot: diagonal legs in phase, hips and knees a quarter period apart.
    fn trot(step: usize) -> [f32; JOINTS] {
        let phase = step as f32 * 0.6;
        let (hip, knee) = (libm::sinf(phase), libm::cosf(phase));
        [hip, knee, -hip, -knee, hip, knee, -hip, -knee]
    }

    #[test]
    fn reward_is_forward_velocity_plus_health_minus_control_and_cost_is_speed() {
        let mut env = AntRun::new();
        env.reset(2);
        // ant_v4.py's weights: 1 on the velocity, 1 healthy, 0.5 on the controls.
        let speed_cost = check_reward_and_cost(&mut env, 80, (1.0, 1.0, 0.5), trot);
        assert!(
            speed_cost > 0.5,
            "legs moved but the torso did not: {speed_cost}"
        );
    }

    /// The ant driven by [`trot`] whatever the agent asks for.
    struct Trotting(AntRun, usize);

    impl Env<27, JOINTS, 1> for Trotting {
        fn reset(&mut self, seed: u64) -> [f32; 27] {
            self.1 = 0;
            self.0.reset(seed)
        }
        fn step(&mut self, _action: &[f32; JOINTS]) -> Result<Transition<27, 1>, EnvError> {
            self.1 += 1;
            self.0.step(&trot(self.1 - 1))
        }
        fn action_bounds(&self) -> ActionBounds<JOINTS> {
            self.0.action_bounds()
        }
        fn max_episode_steps(&self) -> u32 {
            self.0.max_episode_steps()
        }
        fn cost_sum(&self) -> CostSum {
            self.0.cost_sum()
        }
    }

    #[test]
    fn the_episode_cost_is_the_discounted_speed_sum_in_the_core_rollout() {
        use appo_core::agent::{Agent, AgentConfig};
        use appo_core::collect::collect;
        use appo_core::normalize::{Normalizer, RunningStats};
        use appo_core::rollout::{GaeConfig, RolloutBuffer, Sample};
        const STEPS: usize = 60;
        const SEED: u64 = 7;
        // The core's rollout of 60 trotting steps: one episode, cut by the buffer.
        let agent = Agent::<27, 8, JOINTS, 1>::new(&AgentConfig::default(), 1);
        let mut storage = vec![Sample::<27, JOINTS, 1>::ZERO; STEPS];
        let mut buffer = RolloutBuffer::new(&mut storage, GaeConfig::default());
        let log = collect(
            &mut Trotting(AntRun::new(), 0),
            &agent,
            &Normalizer::identity(),
            &mut buffer,
            &mut appo_core::rng::Rng::new(3),
            &mut || SEED,
            &mut RunningStats::new(),
        )
        .unwrap();
        // By hand: the same steps, Σ_t 0.99^t · speed_t.
        let mut env = AntRun::new();
        env.reset(SEED);
        let (mut discounted, mut weights, mut plain) = (0.0f64, 0.0f64, 0.0f64);
        for t in 0..STEPS {
            let step = env.step(&trot(t)).unwrap();
            assert!(!step.terminated, "fell at step {t}");
            let speed = f64::from(step.cost[0]);
            discounted += 0.99f64.powi(t as i32) * speed;
            weights += 0.99f64.powi(t as i32);
            plain += speed;
        }
        assert_eq!((log.episodes, log.partial_steps), (0, STEPS as u64));
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        assert!(
            close(log.partial_cost[0], discounted),
            "{log:?} vs {discounted}"
        );
        assert!(close(log.partial_weight, weights), "{log:?} vs {weights}");
        // 60 steps lose ~1/4 of the weight: the discounted sum is well below the plain one.
        assert!(discounted < 0.8 * plain, "{discounted} vs {plain}");
        // No episode finished: J_c ≈ the weighted speed times 1/(1 − 0.99) = 100.
        let h = log.horizon(COST_SUM, EPISODE_STEPS);
        assert_eq!(h, 100.0);
        let estimate = log.cost_estimate([ANT_COST_LIMIT], h).episode_cost[0];
        let expected = (discounted / weights) as f32 * 100.0;
        assert!(
            (estimate - expected).abs() <= 1e-4 * expected,
            "{estimate} vs {expected}"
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
        let torso = env.body.torso();
        env.world.bodies[torso].set_linvel(Vector::new(0.0, f32::INFINITY, 0.0), true);
        let t = env.step(&[0.0; JOINTS]).unwrap();
        assert!(t.failed && t.terminated);
        assert!(t.obs.iter().all(|x| x.is_finite()));
        assert_eq!(env.step(&[0.0; JOINTS]), Err(EnvError::EpisodeOver));
    }
}

#[cfg(test)]
mod humanoid_tests {
    use super::*;
    use crate::tasks::Task;
    use humanoid::DOFS;

    /// `humanoid.xml`'s joint ranges (degrees), in the actuator order of the observation.
    const RANGES: [(f32, f32); DOFS] = [
        (-75.0, 30.0),
        (-45.0, 45.0),
        (-35.0, 35.0),
        (-25.0, 5.0),
        (-60.0, 35.0),
        (-110.0, 20.0),
        (-160.0, -2.0),
        (-25.0, 5.0),
        (-60.0, 35.0),
        (-110.0, 20.0),
        (-160.0, -2.0),
        (-85.0, 60.0),
        (-85.0, 60.0),
        (-90.0, 50.0),
        (-60.0, 85.0),
        (-60.0, 85.0),
        (-90.0, 50.0),
    ];

    #[test]
    fn humanoid_weighs_what_gymnasium_does_drops_onto_its_feet_and_falls_without_control() {
        let mut env = HumanoidRun::new();
        env.reset(1);
        // Density 1000 on humanoid.xml's geoms: 42.1 kg.
        let mass = env.body.mass(&env.world);
        assert!((mass - 42.1).abs() < 0.3, "mass {mass}");
        for _ in 0..10 {
            env.step(&[0.0; DOFS]).unwrap();
        }
        // The feet start 0.107 m above the ground.
        let z = env.torso().translation().z;
        assert!((1.25..1.35).contains(&z), "z after landing {z}");
        // No controller, no balance: it falls, as MuJoCo's does.
        let fell = (0..300).any(|_| env.step(&[0.0; DOFS]).unwrap().terminated);
        assert!(fell, "stood for 300 steps without control");
    }

    #[test]
    fn humanoid_joints_stay_near_their_ranges_under_bang_bang_control() {
        let mut env = HumanoidRun::new();
        let mut rng = appo_core::rng::Rng::new(3);
        let mut worst: f32 = 0.0;
        for episode in 0..3 {
            env.reset(episode);
            loop {
                let action: [f32; DOFS] =
                    core::array::from_fn(|_| if rng.uniform() < 0.5 { -1.0 } else { 1.0 });
                let t = env.step(&action).unwrap();
                assert!(!t.failed);
                for (angle, (lo, hi)) in t.obs[5..5 + DOFS].iter().zip(RANGES) {
                    let degrees = angle.to_degrees();
                    worst = worst.max(lo - degrees).max(degrees - hi);
                }
                if t.terminated || t.truncated {
                    break;
                }
            }
        }
        // 3.1° with the humanoid's solver settings (see `humanoid::SOLVER`).
        assert!(worst < 6.0, "a joint left its range by {worst} degrees");
    }

    #[test]
    fn humanoid_reward_follows_the_centre_of_mass_and_cost_is_its_speed() {
        let mut env = HumanoidRun::new();
        env.reset(4);
        let wave = |step: usize| -> [f32; DOFS] {
            core::array::from_fn(|j| libm::sinf(step as f32 * 0.4 + j as f32))
        };
        // Gymnasium's weights: 1.25 on the velocity, 5 healthy, 0.1 on MuJoCo's ±0.4 controls.
        let moved = super::tests::check_reward_and_cost(&mut env, 40, (1.25, 5.0, 0.016), wave);
        assert!(
            moved > 0.5,
            "limbs moved but the centre of mass did not: {moved}"
        );
    }
}

/// The patched rapier (`vendor/rapier3d/PATCHES.md`) assembles a multibody's mass matrices from
/// each link's ancestor dofs and solves `M⁻¹·eₖ` once per dof for the unit joint constraints;
/// upstream's code is kept behind a switch. These roll a task out twice in lockstep, once each
/// way, and require every bit to agree.
#[cfg(test)]
mod patched_rapier_tests {
    use super::*;
    use appo_core::rng::Rng;

    /// The body's multibody (rooted at the torso).
    fn multibody<A: Runner<OBS, ACT>, const OBS: usize, const ACT: usize>(
        env: &mut RunTask<A, OBS, ACT>,
    ) -> &mut Multibody {
        let joints = &mut env.world.multibody_joints;
        let link = *joints
            .rigid_body_link(env.body.torso())
            .expect("the torso is a multibody link");
        joints
            .get_multibody_mut(link.multibody)
            .expect("the torso's multibody")
    }

    /// Steps a patched and an upstream copy of the task (upstream's multibody code, and rapier's
    /// default CCD and broad phase) with the same actions for `steps` steps
    /// (uniform in ±1.2, every other episode bang-bang at ±1), resetting both with the next seed
    /// whenever an episode ends, and compares the bits of every observation, reward, cost and
    /// flag. Returns the number of episodes.
    fn same_bits<A: Runner<OBS, ACT>, const OBS: usize, const ACT: usize>(steps: usize) -> u64 {
        let (mut patched, mut upstream) = (
            RunTask::<A, OBS, ACT>::build(0),
            RunTask::<A, OBS, ACT>::build(0),
        );
        let bits = |xs: &[f32]| xs.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut rng = Rng::new(17);
        let mut seed = 0;
        let reset =
            |patched: &mut RunTask<A, OBS, ACT>, upstream: &mut RunTask<A, OBS, ACT>, seed| {
                let obs = patched.reset(seed);
                let reference = upstream.reset(seed);
                multibody(upstream).set_upstream_paths(true);
                // And rapier's defaults for what `ground_world` switches off: continuous
                // collision detection and the broad phase's tree optimiser (the world has not
                // stepped yet, so the fresh broad phase sees every collider at the first step).
                let world = &mut upstream.world;
                world.integration_parameters.max_ccd_substeps =
                    IntegrationParameters::default().max_ccd_substeps;
                world.broad_phase = BroadPhaseBvh::new();
                assert_eq!(bits(&obs), bits(&reference), "reset {seed}");
            };
        reset(&mut patched, &mut upstream, seed);
        for step in 0..steps {
            let action: [f32; ACT] = core::array::from_fn(|_| {
                let a = uniform_in(&mut rng, -1.2, 1.2);
                if seed % 2 == 1 { a.signum() } else { a }
            });
            let (t, reference) = (
                patched.step(&action).unwrap(),
                upstream.step(&action).unwrap(),
            );
            assert!(
                multibody(&mut patched).mass_matrix_was_sparse(),
                "step {step}"
            );
            assert!(
                !multibody(&mut upstream).mass_matrix_was_sparse(),
                "step {step}"
            );
            assert_eq!(bits(&t.obs), bits(&reference.obs), "step {step}");
            assert_eq!(
                t.reward.to_bits(),
                reference.reward.to_bits(),
                "step {step}"
            );
            assert_eq!(bits(&t.cost), bits(&reference.cost), "step {step}");
            assert_eq!(
                (t.terminated, t.truncated, t.failed),
                (reference.terminated, reference.truncated, reference.failed)
            );
            if t.terminated || t.truncated {
                seed += 1;
                reset(&mut patched, &mut upstream, seed);
            }
        }
        seed + 1
    }

    #[test]
    fn ant_run_is_bit_identical_with_upstream_rapier() {
        // One episode to its truncation at 1000 steps, then a bang-bang one.
        let episodes = same_bits::<Ant, 27, { ant::JOINTS }>(1200);
        assert!(episodes >= 2, "{episodes}");
    }

    #[test]
    fn humanoid_run_is_bit_identical_with_upstream_rapier() {
        let episodes = same_bits::<Humanoid, 45, { humanoid::DOFS }>(300);
        assert!(episodes >= 4, "{episodes}");
    }
}
