//! # appo-tests
//!
//! Cross-crate tests of appo. The library itself is empty; the tests live under `tests/`, among
//! them:
//!
//! - `burn_oracle`: burn's autodiff (CPU `flex` backend, `f64`) as an independent oracle for the
//!   hand-written gradients of `appo-core` — the MLP, the Gaussian log-prob, the APPO and PDO
//!   policy losses through the policy network, the critic loss, and the gradients the real
//!   `update()` applies. burn (its `burn-tensor` crate) is a dev-dependency of this crate only.
#![forbid(unsafe_code)]
#![deny(missing_docs)]
