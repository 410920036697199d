//! The networks and optimiser state one training run owns.

use crate::nn::{Adam, AdamConfig, Init, Mlp};
use crate::policy::GaussianPolicy;
use crate::rng::Rng;

/// How an [`Agent`] is built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentConfig {
    /// Weight initialisation of every network.
    pub init: Init,
    /// Initial log standard deviation of the policy (SafePO and Spinning Up use −0.5; OmniSafe's
    /// `GaussianLearningActor` starts at 0).
    pub log_std_init: f32,
    /// Gain of the policy's output layer: small, so initial actions are near zero (CleanRL's
    /// 0.01; OmniSafe does not scale it).
    pub policy_output_gain: f32,
    /// Adam learning rate of the policy.
    pub actor_lr: f32,
    /// Adam learning rate of every critic.
    pub critic_lr: f32,
}

impl Default for AgentConfig {
    /// OmniSafe's PPOLag initialisation and learning rates (Kaiming-uniform, lr 3e-4 for actor
    /// and critics), SafePO's initial log-std, a small policy output gain.
    fn default() -> Self {
        Self {
            init: Init::KaimingUniform,
            log_std_init: -0.5,
            policy_output_gain: 0.01,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
        }
    }
}

/// Policy, reward critic, one critic per cost, and their Adam states.
#[derive(Clone, Debug, PartialEq)]
pub struct Agent<const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    /// The Gaussian policy.
    pub policy: GaussianPolicy<OBS, H, ACT>,
    /// `V(s)` for the reward.
    pub reward_critic: Mlp<OBS, H, 1>,
    /// `V_ci(s)` for each cost.
    pub cost_critics: [Mlp<OBS, H, 1>; M],
    /// Adam state of the policy.
    pub policy_opt: Adam<GaussianPolicy<OBS, H, ACT>>,
    /// Adam state of the reward critic.
    pub reward_opt: Adam<Mlp<OBS, H, 1>>,
    /// Adam state of each cost critic.
    pub cost_opts: [Adam<Mlp<OBS, H, 1>>; M],
}

impl<const OBS: usize, const H: usize, const ACT: usize, const M: usize> Agent<OBS, H, ACT, M> {
    /// A fresh agent; every weight comes from `seed`.
    pub fn new(config: &AgentConfig, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let policy = GaussianPolicy {
            mean: Mlp::init(config.init, config.policy_output_gain, &mut rng),
            log_std: [config.log_std_init; ACT],
        };
        let reward_critic = Mlp::init(config.init, 1.0, &mut rng);
        let cost_critics = core::array::from_fn(|_| Mlp::init(config.init, 1.0, &mut rng));
        Self {
            policy,
            reward_critic,
            cost_critics,
            policy_opt: Adam::new(AdamConfig::with_lr(config.actor_lr)),
            reward_opt: Adam::new(AdamConfig::with_lr(config.critic_lr)),
            cost_opts: core::array::from_fn(|_| Adam::new(AdamConfig::with_lr(config.critic_lr))),
        }
    }

    /// Reward and cost values of a normalised observation.
    pub fn values(&self, obs: &[f32; OBS]) -> (f32, [f32; M]) {
        let value = self.reward_critic.forward(obs)[0];
        let mut cost_value = [0.0; M];
        for (c, critic) in cost_value.iter_mut().zip(self.cost_critics.iter()) {
            *c = critic.forward(obs)[0];
        }
        (value, cost_value)
    }
}
