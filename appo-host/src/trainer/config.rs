//! The training configuration: built-in defaults, TOML overrides, validation that names the key.
//!
//! Defaults follow OmniSafe's PPOLag where the APPO paper is silent (64×64 tanh, lr 3e-4,
//! γ 0.99, GAE λ 0.95, clip 0.2, target KL 0.02, minibatch 64). A TOML file may set any subset of
//! the keys below; unknown keys are errors. The resolved configuration (every key, the cost limit
//! filled in from the task) is written into the run folder as `config.toml`.

use core::fmt;

use appo_core::agent::AgentConfig;
use appo_core::nn::Init;
use appo_core::objective::{
    AppoConfig, CppoPid, Focops, FocopsConfig, FocopsConfigError, Ipo, IpoConfig, IpoConfigError,
    LagrangianConfig, LambdaOptimizer, P3o, P3oConfig, P3oConfigError, PidConfig, PidConfigError,
};
use appo_core::rollout::GaeConfig;
use appo_core::trust_region::{
    Backtracking, CgConfig, OMNISAFE_CG_RESIDUAL_TOL, TrustRegionConfig,
};
use appo_core::update::UpdateConfig;
use serde::{Deserialize, Serialize};

use super::HIDDEN;

/// The algorithms the trainer runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Augmented Proximal Policy Optimization (the paper's method).
    Appo,
    /// PDO / PPO-Lagrangian (APPO's σ = 0 ablation, OmniSafe's PPOLag).
    Pdo,
    /// Unconstrained PPO.
    Ppo,
    /// The exterior-point method: APPO's penalty with λ fixed at 0 (the paper's Figure 5).
    Epm,
    /// CPPO-PID: PPO-Lagrangian with a PID-controlled multiplier (Stooke et al. 2020).
    #[serde(rename = "cppo-pid")]
    CppoPid,
    /// FOCOPS (Zhang, Vuong & Ross 2020).
    Focops,
    /// IPO: a log-barrier penalty (Liu, Ding & Liu 2020).
    Ipo,
    /// P3O: an exact ℓ1 penalty (Zhang et al. 2022).
    P3o,
    /// TRPO-Lagrangian: a trust-region step on the Lagrangian-mixed advantage, λ as PDO's.
    #[serde(rename = "trpo-lag")]
    TrpoLag,
    /// Constrained Policy Optimization (Achiam et al. 2017).
    Cpo,
    /// Projection-Based Constrained Policy Optimization (Yang et al. 2020).
    Pcpo,
}

impl Algo {
    /// Every algorithm, in the order `appo algos` lists them.
    pub const ALL: [Algo; 11] = [
        Algo::Appo,
        Algo::Pdo,
        Algo::Ppo,
        Algo::Epm,
        Algo::CppoPid,
        Algo::Focops,
        Algo::Ipo,
        Algo::P3o,
        Algo::TrpoLag,
        Algo::Cpo,
        Algo::Pcpo,
    ];

    /// The name used on the command line, in run folders and configs.
    pub const fn name(self) -> &'static str {
        match self {
            Algo::Appo => "appo",
            Algo::Pdo => "pdo",
            Algo::Ppo => "ppo",
            Algo::Epm => "epm",
            Algo::CppoPid => "cppo-pid",
            Algo::Focops => "focops",
            Algo::Ipo => "ipo",
            Algo::P3o => "p3o",
            Algo::TrpoLag => "trpo-lag",
            Algo::Cpo => "cpo",
            Algo::Pcpo => "pcpo",
        }
    }

    /// One line on what the algorithm is.
    pub const fn description(self) -> &'static str {
        match self {
            Algo::Appo => "APPO: augmented Lagrangian with multiplier penalty (eq. 14-17)",
            Algo::Pdo => "PDO / PPO-Lagrangian: lambda by Adam ascent, lr 0.035 (OmniSafe PPOLag)",
            Algo::Ppo => "PPO, unconstrained (ignores the cost)",
            Algo::Epm => "exterior-point method: APPO's penalty with lambda fixed at 0",
            Algo::CppoPid => "CPPO-PID: PPO-Lagrangian, lambda from a PID controller (OmniSafe)",
            Algo::Focops => "FOCOPS: first-order KL projection, nu by Adam (OmniSafe)",
            Algo::Ipo => "IPO: log-barrier weight kappa/(b - J_c), capped (OmniSafe)",
            Algo::P3o => "P3O: exact l1 penalty on the clipped cost surrogate, kappa 20",
            Algo::TrpoLag => {
                "TRPO-Lagrangian: trust-region step on the mixed advantage, lambda as pdo's"
            }
            Algo::Cpo => "CPO: trust-region step with the linearised cost constraint (Achiam 2017)",
            Algo::Pcpo => "PCPO: TRPO reward step, then KL projection onto the constraint",
        }
    }
}

/// Weight initialisation scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitScheme {
    /// PyTorch's default (OmniSafe's): Kaiming-uniform with a = √5.
    KaimingUniform,
    /// Orthogonal with gain √2 on hidden layers.
    Orthogonal,
}

/// How PDO's λ climbs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LambdaOpt {
    /// Adam on `−λ (J_c − b)` (OmniSafe).
    Adam,
    /// Projected gradient ascent.
    Sgd,
}

/// How the policy's learning rate changes over a run (`network.actor_lr_decay`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrDecay {
    /// `network.actor_lr` throughout.
    #[default]
    Constant,
    /// From `actor_lr` in the first epoch down by `actor_lr / epochs` per epoch (OmniSafe's
    /// `linear_lr_decay`: PyTorch's `LinearLR` from factor 1 to 0 over the run's epochs, stepped
    /// after each epoch, so epoch `k` (from 0) uses `actor_lr · (epochs − k) / epochs`).
    Linear,
}

/// Network shape and initialisation (`[network]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// Hidden width of every network; this build supports 64 only (a const generic).
    pub hidden: usize,
    /// Weight initialisation.
    pub init: InitScheme,
    /// Initial log standard deviation of the policy.
    pub log_std_init: f32,
    /// Gain of the policy's output layer.
    pub policy_output_gain: f32,
    /// Adam learning rate of the policy.
    pub actor_lr: f32,
    /// Adam learning rate of the critics.
    pub critic_lr: f32,
    /// Schedule of the policy's learning rate over the run.
    pub actor_lr_decay: LrDecay,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        let agent = AgentConfig::default();
        Self {
            hidden: HIDDEN,
            init: InitScheme::KaimingUniform,
            log_std_init: agent.log_std_init,
            policy_output_gain: agent.policy_output_gain,
            actor_lr: agent.actor_lr,
            critic_lr: agent.critic_lr,
            actor_lr_decay: LrDecay::Constant,
        }
    }
}

/// The PPO-family update (`[update]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UpdateSection {
    /// Passes over the rollout per epoch (OmniSafe's `update_iters`).
    pub iterations: u32,
    /// Samples per minibatch.
    pub minibatch: usize,
    /// PPO clip ε.
    pub clip: f32,
    /// KL early stop; 0 disables it.
    pub target_kl: f32,
    /// Global gradient-norm clip.
    pub max_grad_norm: f32,
    /// L2 coefficient on critic weights.
    pub critic_l2: f32,
    /// Entropy bonus coefficient.
    pub entropy_coef: f32,
    /// Lower bound of the policy's log-std.
    pub log_std_min: f32,
    /// Upper bound of the policy's log-std.
    pub log_std_max: f32,
}

impl Default for UpdateSection {
    fn default() -> Self {
        let u = UpdateConfig::default();
        Self {
            iterations: u.epochs,
            minibatch: u.minibatch,
            clip: u.clip,
            target_kl: u.target_kl.unwrap_or(0.0),
            max_grad_norm: u.max_grad_norm,
            critic_l2: u.critic_l2,
            entropy_coef: u.entropy_coef,
            log_std_min: u.log_std_min,
            log_std_max: u.log_std_max,
        }
    }
}

/// Discounts and GAE (`[gae]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaeSection {
    /// Reward discount γ.
    pub gamma: f32,
    /// Reward GAE λ.
    pub lambda: f32,
    /// Cost discount.
    pub cost_gamma: f32,
    /// Cost GAE λ.
    pub cost_lambda: f32,
}

impl Default for GaeSection {
    fn default() -> Self {
        let g = GaeConfig::default();
        Self {
            gamma: g.gamma,
            lambda: g.lambda,
            cost_gamma: g.cost_gamma,
            cost_lambda: g.cost_lambda,
        }
    }
}

/// APPO and EPM (`[appo]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AppoSection {
    /// Initial λ.
    pub lambda_init: f32,
    /// Initial penalty factor σ̄_0 (> 0), per unit of relative violation `(J_c − b)/b`.
    pub sigma_init: f32,
    /// Growth factor ρ ≥ 1 of σ̄ (Algorithm 1).
    pub rho: f32,
    /// Upper bound on σ̄.
    pub sigma_max: f32,
    /// Upper bound on λ.
    pub lambda_max: f32,
    /// κ > 0: the most that measurement noise alone may move λ in one update (the σ in force
    /// is `min(σ̄, κ/SE)`).
    pub noise_step: f32,
    /// β ∈ [0, 1): memory of the running standard error SE of the measured violation.
    pub noise_memory: f32,
    /// c ≥ 0: the cost is held `c·min(SE, 1)` limits below the limit (default 0.15; 0: no
    /// margin, the paper's rule).
    pub noise_margin: f32,
    /// d ≥ 0: the loss's multiplier gains the proportional term `clamp(d·σ̄·ē, −λ, λ)`, ē the
    /// running mean of the measured violation (default 1; 0: none, the paper's rule).
    pub damping: f32,
}

impl Default for AppoSection {
    fn default() -> Self {
        let a = AppoConfig::default();
        Self {
            lambda_init: a.lambda_init,
            sigma_init: a.sigma_init,
            rho: a.rho,
            sigma_max: a.sigma_max,
            lambda_max: a.lambda_max,
            noise_step: a.noise_step,
            noise_memory: a.noise_memory,
            noise_margin: a.noise_margin,
            damping: a.damping,
        }
    }
}

/// PDO (`[pdo]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PdoSection {
    /// Initial λ.
    pub lambda_init: f32,
    /// Learning rate of λ.
    pub lambda_lr: f32,
    /// Upper bound on λ.
    pub lambda_max: f32,
    /// How λ climbs.
    pub optimizer: LambdaOpt,
}

impl Default for PdoSection {
    fn default() -> Self {
        let p = LagrangianConfig::default();
        Self {
            lambda_init: p.lambda_init,
            lambda_lr: p.lambda_lr,
            lambda_max: p.lambda_max,
            optimizer: LambdaOpt::Adam,
        }
    }
}

/// CPPO-PID (`[cppo_pid]`); the core's [`PidConfig`] documents each key and its source.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CppoPidSection {
    /// Proportional gain.
    pub kp: f32,
    /// Integral gain.
    pub ki: f32,
    /// Derivative gain.
    pub kd: f32,
    /// Derivative delay in updates.
    pub d_delay: usize,
    /// EMA factor of the error in the P term.
    pub p_ema_alpha: f32,
    /// EMA factor of the cost in the D term.
    pub d_ema_alpha: f32,
    /// Upper bound on λ (`inf`: none, as OmniSafe under `sum_norm`).
    pub penalty_max: f32,
    /// Initial integral.
    pub lambda_init: f32,
}

impl Default for CppoPidSection {
    fn default() -> Self {
        let p = PidConfig::default();
        Self {
            kp: p.kp,
            ki: p.ki,
            kd: p.kd,
            d_delay: p.d_delay,
            p_ema_alpha: p.p_ema_alpha,
            d_ema_alpha: p.d_ema_alpha,
            penalty_max: p.penalty_max,
            lambda_init: p.lambda_init,
        }
    }
}

/// FOCOPS (`[focops]`); the core's [`FocopsConfig`] documents each key and its source.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FocopsSection {
    /// Temperature λ.
    pub temperature: f32,
    /// KL bound δ of the per-sample mask.
    pub kl_bound: f32,
    /// Initial ν.
    pub nu_init: f32,
    /// Learning rate of ν.
    pub nu_lr: f32,
    /// Upper bound on ν.
    pub nu_max: f32,
    /// How ν climbs.
    pub optimizer: LambdaOpt,
}

impl Default for FocopsSection {
    fn default() -> Self {
        let f = FocopsConfig::default();
        Self {
            temperature: f.temperature,
            kl_bound: f.kl_bound,
            nu_init: f.nu_init,
            nu_lr: f.nu_lr,
            nu_max: f.nu_max,
            optimizer: LambdaOpt::Adam,
        }
    }
}

/// IPO (`[ipo]`); the core's [`IpoConfig`] documents each key and its source.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpoSection {
    /// Barrier coefficient κ, per unit of episodic cost.
    pub kappa: f32,
    /// Cap on the penalty.
    pub penalty_max: f32,
}

impl Default for IpoSection {
    fn default() -> Self {
        let i = IpoConfig::default();
        Self {
            kappa: i.kappa,
            penalty_max: i.penalty_max,
        }
    }
}

/// P3O (`[p3o]`); the core's [`P3oConfig`] documents the key and its source.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct P3oSection {
    /// Penalty factor κ.
    pub kappa: f32,
}

impl Default for P3oSection {
    fn default() -> Self {
        Self {
            kappa: P3oConfig::default().kappa,
        }
    }
}
/// Defines a trust-region method's config section: OmniSafe's settings from `$omnisafe` (see
/// [`TrustRegionConfig`] for each value's source), validation naming `$key.field`, and the
/// core's settings for a task. One struct per section so that a partly written section keeps its
/// own method's defaults.
macro_rules! trust_region_section {
    ($(#[$doc:meta])* $name:ident, $key:literal, $omnisafe:path) => {
        $(#[$doc])*
        ///
        /// The radius and the damping are per action dimension, as OmniSafe's: the core's, whose
        /// KL sums over action dimensions, are these times the task's action size. The critics
        /// take the `[update]` section's minibatch steps, as every algorithm's do.
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            /// KL radius δ per action dimension (OmniSafe's `target_kl`).
            pub max_kl: f32,
            /// Conjugate-gradient iterations.
            pub cg_iters: u32,
            /// Damping added to the Fisher, per action dimension (OmniSafe's `cg_damping`).
            pub damping: f32,
            /// Fractions the line search tries at most.
            pub backtrack_steps: u32,
            /// Factor between successive fractions, in (0, 1).
            pub backtrack_ratio: f32,
            /// The Fisher uses every this-many-th sample of the batch (OmniSafe's
            /// `fvp_sample_freq`).
            pub fvp_sample_freq: usize,
        }

        impl Default for $name {
            fn default() -> Self {
                let t = $omnisafe(1);
                Self {
                    max_kl: t.max_kl,
                    cg_iters: t.cg.iterations,
                    damping: t.damping,
                    backtrack_steps: t.backtracking.steps,
                    backtrack_ratio: t.backtracking.ratio,
                    fvp_sample_freq: t.fvp_sample_freq,
                }
            }
        }

        impl $name {
            /// The core's settings for a policy with `act` action dimensions.
            pub fn core(&self, act: usize) -> TrustRegionConfig {
                TrustRegionConfig {
                    max_kl: self.max_kl * act as f32,
                    damping: self.damping * act as f32,
                    cg: CgConfig {
                        iterations: self.cg_iters,
                        residual_tol: OMNISAFE_CG_RESIDUAL_TOL,
                    },
                    fvp_sample_freq: self.fvp_sample_freq,
                    backtracking: Backtracking {
                        steps: self.backtrack_steps,
                        ratio: self.backtrack_ratio,
                    },
                }
            }

            fn validate(&self) -> Result<(), ConfigError> {
                positive(concat!($key, ".max_kl"), self.max_kl)?;
                at_least(concat!($key, ".cg_iters"), self.cg_iters as u64, 1)?;
                non_negative(concat!($key, ".damping"), self.damping)?;
                at_least(concat!($key, ".backtrack_steps"), self.backtrack_steps as u64, 1)?;
                if !(self.backtrack_ratio > 0.0 && self.backtrack_ratio < 1.0) {
                    return Err(invalid(
                        concat!($key, ".backtrack_ratio"),
                        format!("must lie in (0, 1), got {}", self.backtrack_ratio),
                    ));
                }
                at_least(concat!($key, ".fvp_sample_freq"), self.fvp_sample_freq as u64, 1)
            }
        }
    };
}

trust_region_section!(
    /// TRPO-Lagrangian's policy step (`[trpo_lag]`; 15 backtracking steps). Its λ follows `[pdo]`.
    TrpoLagSection,
    "trpo_lag",
    TrustRegionConfig::trpo
);
trust_region_section!(
    /// CPO's policy step (`[cpo]`; 20 backtracking steps).
    CpoSection,
    "cpo",
    TrustRegionConfig::cpo
);
trust_region_section!(
    /// PCPO's policy step (`[pcpo]`; 200 backtracking steps).
    PcpoSection,
    "pcpo",
    TrustRegionConfig::pcpo
);

/// Default task of `appo train` with no arguments.
pub const DEFAULT_TASK: &str = "ball-circle";
/// Default step budget of `appo train` with no arguments.
pub const DEFAULT_STEPS: u64 = 500_000;

/// The cost limits of a run, one per cost signal. In TOML a single limit is a number
/// (`cost_limit = 25.0`) and several are an array (`cost_limit = [25.0, 10.0]`); on the command
/// line they are comma-separated (`--cost-limit 25,10`).
#[derive(Clone, Debug, PartialEq)]
pub struct CostLimits(pub Vec<f32>);

impl Serialize for CostLimits {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self.0.as_slice() {
            [one] => serializer.serialize_f32(*one),
            many => many.serialize(serializer),
        }
    }
}

impl<'de> Deserialize<'de> for CostLimits {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum OneOrMany {
            One(f32),
            Many(Vec<f32>),
        }
        Ok(match OneOrMany::deserialize(deserializer)? {
            OneOrMany::One(v) => Self(vec![v]),
            OneOrMany::Many(v) => Self(v),
        })
    }
}

impl core::str::FromStr for CostLimits {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        text.split(',')
            .map(|part| {
                part.trim()
                    .parse::<f32>()
                    .map_err(|e| format!("`{part}` is not a number ({e})"))
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Self)
    }
}

impl From<f32> for CostLimits {
    fn from(limit: f32) -> Self {
        Self(vec![limit])
    }
}

/// Everything a training run depends on. Any key may be set in a TOML file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Task name (`appo tasks`).
    pub task: String,
    /// Algorithm.
    pub algo: Algo,
    /// Seed of every random choice of the run.
    pub seed: u64,
    /// Cost limit per episode of each cost signal; absent means the task's own (filled in when
    /// resolved).
    pub cost_limit: Option<CostLimits>,
    /// Environment steps to train for (rounded up to whole epochs).
    pub total_steps: u64,
    /// Environment steps per epoch, over all slots. The default, 30 000, is the APPO authors'
    /// code's: each epoch measures `J_c(π_k)` once for the multiplier rules, and on the noisy
    /// tasks 10 000 steps (8–20 episodes) left APPO's final cost at 1.07–8.4·b (1 M steps);
    /// with 30 000 it is 0.84–1.96·b (2 M steps; `results/2026-12-20-appo-epoch30k/`).
    pub steps_per_epoch: usize,
    /// Environment slots per epoch; results depend on this, never on the thread count.
    pub num_envs: usize,
    /// Write a checkpoint every this many epochs (and always after the last).
    pub checkpoint_every: u32,
    /// Normalise observations with running statistics.
    pub normalize_obs: bool,
    /// Clip of normalised observations.
    pub obs_clip: f32,
    /// Episodes of the deterministic evaluation after training.
    pub eval_episodes: u32,
    /// Seed of the first evaluation episode (episode `i` uses `eval_seed + i`).
    pub eval_seed: u64,
    /// Networks and learning rates.
    pub network: NetworkConfig,
    /// The update.
    pub update: UpdateSection,
    /// Discounts and GAE.
    pub gae: GaeSection,
    /// APPO and EPM.
    pub appo: AppoSection,
    /// PDO (and TRPO-L's λ).
    pub pdo: PdoSection,
    /// CPPO-PID.
    pub cppo_pid: CppoPidSection,
    /// FOCOPS.
    pub focops: FocopsSection,
    /// IPO.
    pub ipo: IpoSection,
    /// P3O.
    pub p3o: P3oSection,
    /// TRPO-Lagrangian's trust-region step.
    pub trpo_lag: TrpoLagSection,
    /// CPO's trust-region step.
    pub cpo: CpoSection,
    /// PCPO's trust-region step.
    pub pcpo: PcpoSection,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            task: DEFAULT_TASK.to_owned(),
            algo: Algo::Appo,
            seed: 0,
            cost_limit: None,
            total_steps: DEFAULT_STEPS,
            steps_per_epoch: 30_000,
            num_envs: 4,
            checkpoint_every: 1,
            normalize_obs: true,
            obs_clip: appo_core::normalize::DEFAULT_CLIP,
            eval_episodes: 10,
            eval_seed: 1_000_000,
            network: NetworkConfig::default(),
            update: UpdateSection::default(),
            gae: GaeSection::default(),
            appo: AppoSection::default(),
            pdo: PdoSection::default(),
            cppo_pid: CppoPidSection::default(),
            focops: FocopsSection::default(),
            ipo: IpoSection::default(),
            p3o: P3oSection::default(),
            trpo_lag: TrpoLagSection::default(),
            cpo: CpoSection::default(),
            pcpo: PcpoSection::default(),
        }
    }
}

/// A configuration that cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub enum ConfigError {
    /// The TOML text did not parse, named an unknown key or gave a key a value of the wrong type
    /// (the error names the key and its line).
    Parse(toml::de::Error),
    /// A value outside its domain.
    Invalid {
        /// The key, as a dotted TOML path (`appo.rho`).
        key: &'static str,
        /// What is wrong with it.
        message: String,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Parse(e) => write!(f, "config: {e}"),
            Self::Invalid { key, message } => write!(f, "config key `{key}`: {message}"),
        }
    }
}

impl std::error::Error for ConfigError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Parse(e) => Some(e),
            Self::Invalid { .. } => None,
        }
    }
}

/// Most environment slots an epoch may have: each is a physics world of its own.
pub const MAX_ENVS: usize = 4096;

/// One key whose value differs between two configurations.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Difference {
    /// The key, as a dotted TOML path (`appo.rho`).
    pub key: String,
    /// Its value in the stored (the run's) configuration, as TOML, or `(unset)`.
    pub stored: String,
    /// Its value in the given configuration.
    pub given: String,
}

/// Every key whose value differs between `stored` and `given`, in key order.
pub fn differences(stored: &Config, given: &Config) -> Vec<Difference> {
    let (a, b) = (stored.to_table(), given.to_table());
    let mut keys = Vec::new();
    differing_keys(&a, &b, "", &mut keys);
    let value = |t: &toml::Table, key: &str| {
        let (section, name) = key
            .split_once('.')
            .map_or((None, key), |(s, n)| (Some(s), n));
        let table = match section {
            Some(s) => t.get(s).and_then(toml::Value::as_table),
            None => Some(t),
        };
        table
            .and_then(|t| t.get(name))
            .map_or("(unset)".to_owned(), toml::Value::to_string)
    };
    keys.into_iter()
        .map(|key| Difference {
            stored: value(&a, &key),
            given: value(&b, &key),
            key,
        })
        .collect()
}

/// Dotted keys whose values differ between two TOML tables.
fn differing_keys(a: &toml::Table, b: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    for k in keys {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match (a.get(k), b.get(k)) {
            (Some(toml::Value::Table(ta)), Some(toml::Value::Table(tb))) => {
                differing_keys(ta, tb, &key, out)
            }
            (Some(va), Some(vb)) if va == vb => {}
            _ => out.push(key),
        }
    }
}

/// Sets every key of `over` in `base`, section by section.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

fn invalid(key: &'static str, message: String) -> ConfigError {
    ConfigError::Invalid { key, message }
}

fn positive(key: &'static str, v: f32) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            key,
            format!("must be a finite number > 0, got {v}"),
        ))
    }
}

fn non_negative(key: &'static str, v: f32) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(
            key,
            format!("must be a finite number >= 0, got {v}"),
        ))
    }
}

fn unit(key: &'static str, v: f32) -> Result<(), ConfigError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(key, format!("must lie in [0, 1], got {v}")))
    }
}

fn at_least(key: &'static str, v: u64, min: u64) -> Result<(), ConfigError> {
    if v >= min {
        Ok(())
    } else {
        Err(invalid(key, format!("must be at least {min}, got {v}")))
    }
}

impl Config {
    /// Parses TOML text over the defaults.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(ConfigError::Parse)
    }

    /// Parses TOML text over `base`: the keys the text sets replace `base`'s, the others stay.
    pub fn from_toml_over(base: &Config, text: &str) -> Result<Self, ConfigError> {
        // Over the defaults first: unknown keys and wrong types are reported with their line.
        Self::from_toml(text)?;
        let over: toml::Table = toml::from_str(text).map_err(ConfigError::Parse)?;
        let mut table = base.to_table();
        merge(&mut table, over);
        toml::Value::Table(table)
            .try_into()
            .map_err(ConfigError::Parse)
    }

    /// This configuration as a TOML table (every key).
    pub fn to_table(&self) -> toml::Table {
        toml::Table::try_from(self).expect("a Config is a TOML table")
    }

    /// The TOML text of this configuration (every key).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a Config always serialises")
    }

    /// Checks every value; the error names the first bad key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Some(limits) = &self.cost_limit {
            if limits.0.is_empty() {
                return Err(invalid("cost_limit", "needs at least one limit".into()));
            }
            for &limit in &limits.0 {
                non_negative("cost_limit", limit)?;
            }
        }
        at_least("total_steps", self.total_steps, 1)?;
        at_least("num_envs", self.num_envs as u64, 1)?;
        at_least(
            "steps_per_epoch",
            self.steps_per_epoch as u64,
            self.num_envs as u64,
        )?;
        if self.steps_per_epoch > u32::MAX as usize {
            return Err(invalid("steps_per_epoch", "must fit in 32 bits".into()));
        }
        if self.num_envs > MAX_ENVS {
            return Err(invalid(
                "num_envs",
                format!(
                    "at most {MAX_ENVS} slots (each is a physics world), got {}",
                    self.num_envs
                ),
            ));
        }
        // The epoch counter is 32 bits (checkpoint, metrics): a budget beyond 2^32 - 1 epochs
        // would wrap it.
        let epochs = self.total_steps.div_ceil(self.steps_per_epoch as u64);
        if epochs > u64::from(u32::MAX) {
            return Err(invalid(
                "total_steps",
                format!(
                    "{} steps are {epochs} epochs of steps_per_epoch = {}; at most {} epochs",
                    self.total_steps,
                    self.steps_per_epoch,
                    u32::MAX
                ),
            ));
        }
        at_least("eval_episodes", self.eval_episodes as u64, 1)?;
        at_least("checkpoint_every", self.checkpoint_every as u64, 1)?;
        positive("obs_clip", self.obs_clip)?;
        let n = &self.network;
        if n.hidden != HIDDEN {
            return Err(invalid(
                "network.hidden",
                format!(
                    "this build has hidden width {HIDDEN} (a const generic), got {}",
                    n.hidden
                ),
            ));
        }
        if !n.log_std_init.is_finite() {
            return Err(invalid("network.log_std_init", "must be finite".into()));
        }
        positive("network.policy_output_gain", n.policy_output_gain)?;
        positive("network.actor_lr", n.actor_lr)?;
        positive("network.critic_lr", n.critic_lr)?;
        let u = &self.update;
        at_least("update.iterations", u.iterations as u64, 1)?;
        at_least("update.minibatch", u.minibatch as u64, 1)?;
        positive("update.clip", u.clip)?;
        non_negative("update.target_kl", u.target_kl)?;
        positive("update.max_grad_norm", u.max_grad_norm)?;
        non_negative("update.critic_l2", u.critic_l2)?;
        non_negative("update.entropy_coef", u.entropy_coef)?;
        if !(u.log_std_min.is_finite() && u.log_std_max.is_finite()) {
            return Err(invalid(
                "update.log_std_min",
                "bounds must be finite".into(),
            ));
        }
        if u.log_std_min > u.log_std_max {
            return Err(invalid(
                "update.log_std_max",
                format!("must be >= update.log_std_min ({})", u.log_std_min),
            ));
        }
        let g = &self.gae;
        unit("gae.gamma", g.gamma)?;
        unit("gae.lambda", g.lambda)?;
        unit("gae.cost_gamma", g.cost_gamma)?;
        unit("gae.cost_lambda", g.cost_lambda)?;
        let a = &self.appo;
        non_negative("appo.lambda_init", a.lambda_init)?;
        positive("appo.sigma_init", a.sigma_init)?;
        if !(a.rho.is_finite() && a.rho >= 1.0) {
            return Err(invalid("appo.rho", format!("must be >= 1, got {}", a.rho)));
        }
        if !(a.sigma_max.is_finite() && a.sigma_max >= a.sigma_init) {
            return Err(invalid(
                "appo.sigma_max",
                format!(
                    "must be >= appo.sigma_init ({}), got {}",
                    a.sigma_init, a.sigma_max
                ),
            ));
        }
        if !(a.lambda_max.is_finite() && a.lambda_max >= a.lambda_init) {
            return Err(invalid(
                "appo.lambda_max",
                format!(
                    "must be >= appo.lambda_init ({}), got {}",
                    a.lambda_init, a.lambda_max
                ),
            ));
        }
        positive("appo.noise_step", a.noise_step)?;
        if !(0.0..1.0).contains(&a.noise_memory) {
            return Err(invalid(
                "appo.noise_memory",
                format!("must lie in [0, 1), got {}", a.noise_memory),
            ));
        }
        non_negative("appo.noise_margin", a.noise_margin)?;
        non_negative("appo.damping", a.damping)?;
        let p = &self.pdo;
        non_negative("pdo.lambda_init", p.lambda_init)?;
        non_negative("pdo.lambda_lr", p.lambda_lr)?;
        non_negative("pdo.lambda_max", p.lambda_max)?;
        self.validate_baselines()
    }

    /// The baselines' sections (the trust-region ones check their own), by their core constructors (which name the field).
    fn validate_baselines(&self) -> Result<(), ConfigError> {
        CppoPid::<1>::new(self.cppo_pid_config())
            .map_err(|e| invalid(cppo_pid_key(&e), e.to_string()))?;
        Focops::<1>::new(self.focops_config())
            .map_err(|e| invalid(focops_key(&e), e.to_string()))?;
        Ipo::<1>::new(self.ipo_config()).map_err(|e| invalid(ipo_key(&e), e.to_string()))?;
        P3o::new(self.p3o_config()).map_err(|e| invalid(p3o_key(&e), e.to_string()))?;
        self.trpo_lag.validate()?;
        self.cpo.validate()?;
        self.pcpo.validate()
    }

    /// The first cost's limit (resolved configs always have one).
    pub fn limit(&self) -> f32 {
        self.cost_limit
            .as_ref()
            .and_then(|l| l.0.first().copied())
            .unwrap_or(0.0)
    }

    /// The limits of a task with `M` costs; the error names `cost_limit` when their number is
    /// not `M`.
    pub fn limits<const M: usize>(&self) -> Result<[f32; M], ConfigError> {
        let limits = self.cost_limit.as_ref().map_or(&[][..], |l| l.0.as_slice());
        <[f32; M]>::try_from(limits).map_err(|_| {
            invalid(
                "cost_limit",
                format!(
                    "task `{}` has {M} cost signal(s), got {} limit(s)",
                    self.task,
                    limits.len()
                ),
            )
        })
    }

    /// Epochs the run takes: `total_steps / steps_per_epoch`, rounded up ([`Config::validate`]
    /// refuses budgets beyond `u32::MAX` epochs; this saturates there).
    pub fn epochs(&self) -> u32 {
        let epochs = self
            .total_steps
            .div_ceil(self.steps_per_epoch.max(1) as u64);
        u32::try_from(epochs).unwrap_or(u32::MAX)
    }

    /// Checks that this is a run folder's configuration: valid, with its cost limit filled in.
    pub fn validate_resolved(&self) -> Result<(), ConfigError> {
        self.validate()?;
        if self.cost_limit.is_none() {
            return Err(invalid(
                "cost_limit",
                "missing: a run's config.toml has the task's limit filled in".into(),
            ));
        }
        Ok(())
    }

    /// The policy's learning rate in epoch `epoch` (from 0) under `network.actor_lr_decay`.
    pub fn actor_lr_at(&self, epoch: u32) -> f32 {
        let lr = self.network.actor_lr;
        match self.network.actor_lr_decay {
            LrDecay::Constant => lr,
            LrDecay::Linear => {
                let epochs = self.epochs().max(1);
                let left = epochs.saturating_sub(epoch);
                (f64::from(lr) * f64::from(left) / f64::from(epochs)) as f32
            }
        }
    }

    /// The core's agent configuration.
    pub fn agent(&self) -> AgentConfig {
        let n = &self.network;
        AgentConfig {
            init: match n.init {
                InitScheme::KaimingUniform => Init::KaimingUniform,
                InitScheme::Orthogonal => Init::Orthogonal {
                    gain: core::f32::consts::SQRT_2,
                },
            },
            log_std_init: n.log_std_init,
            policy_output_gain: n.policy_output_gain,
            actor_lr: n.actor_lr,
            critic_lr: n.critic_lr,
        }
    }

    /// The core's update configuration.
    pub fn update_config(&self) -> UpdateConfig {
        let u = &self.update;
        UpdateConfig {
            epochs: u.iterations,
            minibatch: u.minibatch,
            clip: u.clip,
            target_kl: (u.target_kl > 0.0).then_some(u.target_kl),
            max_grad_norm: u.max_grad_norm,
            critic_l2: u.critic_l2,
            entropy_coef: u.entropy_coef,
            log_std_min: u.log_std_min,
            log_std_max: u.log_std_max,
        }
    }

    /// The core's GAE configuration.
    pub fn gae_config(&self) -> GaeConfig {
        let g = &self.gae;
        GaeConfig {
            gamma: g.gamma,
            lambda: g.lambda,
            cost_gamma: g.cost_gamma,
            cost_lambda: g.cost_lambda,
        }
    }

    /// The core's APPO configuration (EPM sets `update_lambda = false` itself).
    pub fn appo_config(&self) -> AppoConfig {
        let a = &self.appo;
        AppoConfig {
            lambda_init: a.lambda_init,
            sigma_init: a.sigma_init,
            rho: a.rho,
            sigma_max: a.sigma_max,
            lambda_max: a.lambda_max,
            noise_step: a.noise_step,
            noise_memory: a.noise_memory,
            noise_margin: a.noise_margin,
            damping: a.damping,
            update_lambda: true,
        }
    }

    /// The core's CPPO-PID configuration.
    pub fn cppo_pid_config(&self) -> PidConfig {
        let p = &self.cppo_pid;
        PidConfig {
            kp: p.kp,
            ki: p.ki,
            kd: p.kd,
            d_delay: p.d_delay,
            p_ema_alpha: p.p_ema_alpha,
            d_ema_alpha: p.d_ema_alpha,
            penalty_max: p.penalty_max,
            lambda_init: p.lambda_init,
        }
    }

    /// The core's FOCOPS configuration.
    pub fn focops_config(&self) -> FocopsConfig {
        let f = &self.focops;
        FocopsConfig {
            temperature: f.temperature,
            kl_bound: f.kl_bound,
            nu_init: f.nu_init,
            nu_lr: f.nu_lr,
            nu_max: f.nu_max,
            optimizer: match f.optimizer {
                LambdaOpt::Adam => LambdaOptimizer::Adam,
                LambdaOpt::Sgd => LambdaOptimizer::Sgd,
            },
        }
    }

    /// The core's IPO configuration.
    pub fn ipo_config(&self) -> IpoConfig {
        IpoConfig {
            kappa: self.ipo.kappa,
            penalty_max: self.ipo.penalty_max,
        }
    }

    /// The core's P3O configuration.
    pub fn p3o_config(&self) -> P3oConfig {
        P3oConfig {
            kappa: self.p3o.kappa,
        }
    }

    /// The core's PDO configuration.
    pub fn pdo_config(&self) -> LagrangianConfig {
        let p = &self.pdo;
        LagrangianConfig {
            lambda_init: p.lambda_init,
            lambda_lr: p.lambda_lr,
            lambda_max: p.lambda_max,
            optimizer: match p.optimizer {
                LambdaOpt::Adam => LambdaOptimizer::Adam,
                LambdaOpt::Sgd => LambdaOptimizer::Sgd,
            },
        }
    }
}

/// The dotted key of a `[cppo_pid]` error.
fn cppo_pid_key(e: &PidConfigError) -> &'static str {
    match e {
        PidConfigError::Kp(_) => "cppo_pid.kp",
        PidConfigError::Ki(_) => "cppo_pid.ki",
        PidConfigError::Kd(_) => "cppo_pid.kd",
        PidConfigError::DDelay(_) => "cppo_pid.d_delay",
        PidConfigError::PEmaAlpha(_) => "cppo_pid.p_ema_alpha",
        PidConfigError::DEmaAlpha(_) => "cppo_pid.d_ema_alpha",
        PidConfigError::PenaltyMax(_) => "cppo_pid.penalty_max",
        PidConfigError::LambdaInit(_) => "cppo_pid.lambda_init",
    }
}

/// The dotted key of a `[focops]` error.
fn focops_key(e: &FocopsConfigError) -> &'static str {
    match e {
        FocopsConfigError::Temperature(_) => "focops.temperature",
        FocopsConfigError::KlBound(_) => "focops.kl_bound",
        FocopsConfigError::NuInit(_) => "focops.nu_init",
        FocopsConfigError::NuLr(_) => "focops.nu_lr",
        FocopsConfigError::NuMax(_) => "focops.nu_max",
    }
}

/// The dotted key of an `[ipo]` error.
fn ipo_key(e: &IpoConfigError) -> &'static str {
    match e {
        IpoConfigError::Kappa(_) => "ipo.kappa",
        IpoConfigError::PenaltyMax(_) => "ipo.penalty_max",
    }
}

/// The dotted key of a `[p3o]` error.
fn p3o_key(e: &P3oConfigError) -> &'static str {
    match e {
        P3oConfigError::Kappa(_) => "p3o.kappa",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_toml() {
        let c = Config::default();
        c.validate().unwrap();
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
        let c = Config {
            cost_limit: Some(3.0.into()),
            ..Config::default()
        };
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
    }

    /// Each section keeps its own line-search length when only some keys are set, and the core
    /// settings scale the per-dimension radius and damping by the action size.
    #[test]
    fn trust_region_sections_default_to_omnisafe() {
        let c = Config::from_toml("algo = \"cpo\"\n[cpo]\nmax_kl = 0.02\n[pcpo]\ncg_iters = 10\n")
            .unwrap();
        c.validate().unwrap();
        assert_eq!(c.algo, Algo::Cpo);
        assert_eq!((c.cpo.max_kl, c.cpo.backtrack_steps), (0.02, 20));
        assert_eq!((c.pcpo.cg_iters, c.pcpo.backtrack_steps), (10, 200));
        assert_eq!(c.trpo_lag.backtrack_steps, 15);
        assert_eq!(c.trpo_lag.core(2), TrustRegionConfig::trpo(2));
        assert_eq!(Config::default().cpo.core(2), TrustRegionConfig::cpo(2));
        assert_eq!(Config::default().pcpo.core(3), TrustRegionConfig::pcpo(3));
        let text = Config {
            algo: Algo::TrpoLag,
            ..Config::default()
        }
        .to_toml();
        assert!(text.contains("algo = \"trpo-lag\""), "{text}");
        assert_eq!(Config::from_toml(&text).unwrap().algo, Algo::TrpoLag);
    }

    #[test]
    fn linear_actor_lr_decay_follows_omnisafe() {
        let mut c = Config {
            total_steps: 40_000,
            steps_per_epoch: 10_000,
            ..Config::default()
        };
        c.network.actor_lr = 4e-4;
        assert_eq!(c.epochs(), 4);
        for epoch in 0..5 {
            assert_eq!(c.actor_lr_at(epoch), 4e-4, "constant by default");
        }
        c.network.actor_lr_decay = LrDecay::Linear;
        let lrs: Vec<f32> = (0..5).map(|e| c.actor_lr_at(e)).collect();
        for (lr, expected) in lrs.iter().zip([4e-4, 3e-4, 2e-4, 1e-4, 0.0f32]) {
            assert!((lr - expected).abs() <= 1e-10, "{lrs:?}");
        }
        let parsed = Config::from_toml("[network]\nactor_lr_decay = \"linear\"\n").unwrap();
        assert_eq!(parsed.network.actor_lr_decay, LrDecay::Linear);
        let err = Config::from_toml("[network]\nactor_lr_decay = \"cosine\"\n").unwrap_err();
        assert!(err.to_string().contains("cosine"), "{err}");
    }

    #[test]
    fn errors_name_the_key() {
        let err = Config::from_toml("[appo]\nrhoo = 2.0\n").unwrap_err();
        assert!(err.to_string().contains("rhoo"), "{err}");
        let err = Config::from_toml("bogus = 1\n").unwrap_err();
        assert!(err.to_string().contains("bogus"), "{err}");
        let cases = [
            ("cost_limit = -1.0", "cost_limit"),
            ("[appo]\nsigma_init = 0.0", "appo.sigma_init"),
            ("[appo]\nsigma_init = -2.0", "appo.sigma_init"),
            ("[appo]\nrho = 0.5", "appo.rho"),
            ("[appo]\nnoise_step = 0.0", "appo.noise_step"),
            ("[appo]\nnoise_memory = 1.0", "appo.noise_memory"),
            ("[appo]\nnoise_memory = -0.5", "appo.noise_memory"),
            ("[appo]\nnoise_step = nan", "appo.noise_step"),
            ("[appo]\nnoise_margin = -0.1", "appo.noise_margin"),
            ("[appo]\nnoise_margin = inf", "appo.noise_margin"),
            ("[appo]\ndamping = -1", "appo.damping"),
            ("[appo]\ndamping = nan", "appo.damping"),
            ("[update]\nminibatch = 0", "update.minibatch"),
            ("steps_per_epoch = 0", "steps_per_epoch"),
            ("[gae]\ngamma = 1.5", "gae.gamma"),
            ("[network]\nhidden = 32", "network.hidden"),
            ("total_steps = 128849018880000", "total_steps"),
            ("eval_episodes = 0", "eval_episodes"),
            ("num_envs = 5000\nsteps_per_epoch = 5000", "num_envs"),
            ("[cpo]\nmax_kl = 0.0", "cpo.max_kl"),
            ("[pcpo]\nbacktrack_ratio = 1.0", "pcpo.backtrack_ratio"),
            ("[trpo_lag]\ncg_iters = 0", "trpo_lag.cg_iters"),
            (
                "[trpo_lag]\nfvp_sample_freq = 0",
                "trpo_lag.fvp_sample_freq",
            ),
        ];
        for (text, key) in cases {
            let err = Config::from_toml(text).unwrap().validate().unwrap_err();
            assert!(
                matches!(&err, ConfigError::Invalid { key: k, .. } if *k == key),
                "{text}: {err}"
            );
            assert!(err.to_string().contains(key));
        }
    }

    #[test]
    fn the_epoch_count_never_wraps() {
        let per_epoch = Config::default().steps_per_epoch as u64;
        let c = Config {
            total_steps: (u64::from(u32::MAX) + 1) * per_epoch,
            ..Config::default()
        };
        assert!(c.validate().is_err());
        assert_eq!(c.epochs(), u32::MAX);
        let c = Config {
            total_steps: u64::from(u32::MAX) * per_epoch,
            ..Config::default()
        };
        c.validate().unwrap();
        assert_eq!(c.epochs(), u32::MAX);
    }

    #[test]
    fn a_file_over_a_base_changes_only_its_keys() {
        let mut base = Config {
            task: "bandit".into(),
            steps_per_epoch: 400,
            cost_limit: Some(2.0.into()),
            ..Config::default()
        };
        base.appo.rho = 1.5;
        let over = Config::from_toml_over(&base, "seed = 9\n[appo]\nsigma_max = 50.0\n").unwrap();
        let mut expected = base.clone();
        expected.seed = 9;
        expected.appo.sigma_max = 50.0;
        assert_eq!(over, expected);
        assert_eq!(Config::from_toml_over(&base, "").unwrap(), base);
        let err = Config::from_toml_over(&base, "[appo]\nrhoo = 1.0\n").unwrap_err();
        assert!(err.to_string().contains("rhoo"), "{err}");
    }

    #[test]
    fn differences_name_each_key_with_both_values() {
        let a = Config::default();
        let mut b = Config {
            seed: 5,
            cost_limit: Some(1.0.into()),
            ..Config::default()
        };
        b.appo.rho = 2.0;
        let d = differences(&a, &b);
        let keys: Vec<&str> = d.iter().map(|d| d.key.as_str()).collect();
        assert_eq!(keys, ["appo.rho", "cost_limit", "seed"]);
        assert_eq!(
            (d[1].stored.as_str(), d[1].given.as_str()),
            ("(unset)", "1.0")
        );
        assert_eq!((d[2].stored.as_str(), d[2].given.as_str()), ("0", "5"));
        assert!(differences(&a, &a).is_empty());
    }

    #[test]
    fn baseline_sections_name_the_key() {
        let err = Config::from_toml("[cppo_pid]\nkpp = 0.1\n").unwrap_err();
        assert!(err.to_string().contains("kpp"), "{err}");
        let err = Config::from_toml("[focops]\nlam = 1.5\n").unwrap_err();
        assert!(err.to_string().contains("lam"), "{err}");
        let cases = [
            ("[cppo_pid]\nkp = -0.1", "cppo_pid.kp"),
            ("[cppo_pid]\nki = nan", "cppo_pid.ki"),
            ("[cppo_pid]\nd_delay = 0", "cppo_pid.d_delay"),
            ("[cppo_pid]\nd_delay = 1000", "cppo_pid.d_delay"),
            ("[cppo_pid]\np_ema_alpha = 1.0", "cppo_pid.p_ema_alpha"),
            ("[cppo_pid]\npenalty_max = 0.0", "cppo_pid.penalty_max"),
            ("[cppo_pid]\nlambda_init = -1.0", "cppo_pid.lambda_init"),
            ("[focops]\ntemperature = 0.0", "focops.temperature"),
            ("[focops]\nkl_bound = -0.02", "focops.kl_bound"),
            ("[focops]\nnu_init = 5.0", "focops.nu_init"),
            ("[focops]\nnu_lr = -1.0", "focops.nu_lr"),
            ("[ipo]\nkappa = 0.0", "ipo.kappa"),
            ("[ipo]\npenalty_max = inf", "ipo.penalty_max"),
            ("[p3o]\nkappa = -20.0", "p3o.kappa"),
        ];
        for (text, key) in cases {
            let err = Config::from_toml(text).unwrap().validate().unwrap_err();
            assert!(
                matches!(&err, ConfigError::Invalid { key: k, .. } if *k == key),
                "{text}: {err}"
            );
            assert!(err.to_string().contains(key), "{err}");
        }
        // OmniSafe's uncapped PID multiplier is a valid configuration, and survives the
        // resolved config's round trip.
        let open =
            Config::from_toml("algo = \"cppo-pid\"\n[cppo_pid]\npenalty_max = inf\n").unwrap();
        open.validate().unwrap();
        assert_eq!(open.algo, Algo::CppoPid);
        assert_eq!(Config::from_toml(&open.to_toml()).unwrap(), open);
        for algo in Algo::ALL {
            let text = format!("algo = \"{}\"\n", algo.name());
            assert_eq!(Config::from_toml(&text).unwrap().algo, algo, "{text}");
        }
    }
}
