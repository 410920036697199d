//! # appo-host
//!
//! The host side of appo: the rapier3d safe-RL tasks of issue 3 behind the core's `Env` trait.
//!
//! Map of the crate:
//! - [`kernels`]: the core's tile kernels compiled for AVX2 and AVX-512, chosen at run time.
//! - [`tasks`]: the task registry, the agents (point, car, ball, ant), the task kinds (circle,
//!   goal, button, run), pseudo-lidar, body sensors and the SVG top-down picture.
//! - [`trainer`]: the trainer and the `appo` command line (issue 4).
//! - [`sweep`]: grids of runs on this machine or a Slurm cluster, merged into Table 1 (issue 12).
// Denied, not forbidden: `kernels` calls the copies compiled for the features it detected.
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub mod kernels;
pub mod sweep;
pub mod tasks;
pub mod trainer;
