//! # appo-core
//!
//! The `no_std` policy core of appo: everything that must give the same bits on a workstation and
//! on a Cortex-M. Fixed-size networks with hand-written backprop, a diagonal Gaussian policy, a
//! running observation normaliser, a fixed-capacity rollout buffer with GAE, the PPO-family update
//! written once, the objectives that differ behind one trait (APPO, PPO, PDO, the first-order
//! baselines CPPO-PID, FOCOPS, IPO, P3O and the trust-region methods TRPO-Lagrangian, CPO and
//! PCPO), the `Env` trait and the weight blob.
//!
//! Map of the crate:
//! - [`math`]: the only caller of libm; every transcendental goes through it.
//! - [`rng`]: seeded PRNG and Gaussian sampling.
//! - [`nn`]: `Dense<I, O>`, `Mlp<I, H, O>`, forward-mode products, the parameter visitor and its
//!   vector operations, and Adam.
//! - [`policy`]: the diagonal Gaussian policy.
//! - [`normalize`]: running observation statistics, frozen for deployment.
//! - [`rollout`]: the rollout buffer, GAE and advantage normalisation.
//! - [`objective`]: the objective trait and APPO, PPO, PDO, CPPO-PID, FOCOPS, IPO, P3O, TRPO-L,
//!   CPO and PCPO behind it.
//! - [`update`]: the update loop (the critics' epochs × minibatches, and the policy's proximal or
//!   trust-region step), calling the objective.
//! - [`epoch`]: collect → update, written once for the trainer, the tests and the firmware.
//! - [`trust_region`]: the Fisher-vector product, conjugate gradient, the TRPO, CPO and PCPO
//!   steps and the backtracking line search.
//! - [`agent`]: the networks and optimiser state that one training run owns.
//! - [`env`](mod@env): the environment trait, [`collect`]: running a policy in one to fill a buffer, and
//!   [`cmdp`]: small analytic CMDPs that run anywhere.
//! - [`blob`]: the deployment blob (versioned, little-endian, CRC-32).
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
// Index loops mirror the subscripts of the equations they implement (W[o][k]·x[k]).
#![allow(clippy::needless_range_loop)]

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod agent;
pub mod blob;
pub mod cmdp;
pub mod collect;
pub mod crc;
pub mod env;
pub mod epoch;
pub mod math;
pub mod nn;
pub mod normalize;
pub mod objective;
pub mod policy;
pub mod rng;
pub mod rollout;
pub mod trust_region;
pub mod update;
