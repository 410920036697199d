// The firmware's network sizes: the one definition that `build.rs` checks the blob against, that
// `main.rs` decodes with, and that the QEMU deployment test in `tests/` compiles for the host.
// (No inner doc comments here: build.rs pulls this file in with `include!`.)

/// Observations of the deployed policy: the navigation tasks' 60 (accelerometer, velocimeter,
/// gyro and magnetometer, 3 each, and three 16-bin lidars).
pub const OBS: usize = 60;

/// Width of both tanh hidden layers (16 with the `hidden-16` feature, for the size figures).
pub const HIDDEN: usize = if cfg!(feature = "hidden-16") { 16 } else { 64 };

/// Action dimensions of the deployed policy.
pub const ACT: usize = 2;
