//! The deployment test: `firmware-example/` cross-compiled for the Cortex-M4F and run in QEMU's
//! `mps2-an386` must print exactly the bits that `appo-core` computes on this host.
//!
//! - Inference: for a blob this test writes (and for the committed default blob), every action the
//!   firmware prints for the fixed probe observations equals, bit for bit, the host's
//!   `Deployed::act` on the same observations; a refused observation gives the same typed error.
//! - Learning: the firmware's few on-device APPO updates on the core's two-context bandit give the
//!   same multipliers, episode statistics and weight digest as the same run on the host.
//! - A blob of the wrong size fails the firmware build with a message that names the size.
//!
//! Needs `qemu-system-arm` and the `thumbv7em-none-eabihf` target (`scripts/setup-test-deps.sh`);
//! without them the tests fail rather than skip.

mod qemu;

#[allow(unexpected_cfgs)] // `sizes.rs` reads a feature of the firmware crate, off here.
#[path = "../../firmware-example/src/sizes.rs"]
mod sizes;

#[path = "../../firmware-example/src/probe.rs"]
mod probe;

#[path = "../../firmware-example/src/learn.rs"]
mod learn;

use std::fs;
use std::path::Path;

use appo_core::blob::{self, Deployed};
use appo_core::crc::crc32;
use appo_core::env::ActionBounds;
use appo_core::nn::{Init, Mlp};
use appo_core::normalize::Normalizer;
use appo_core::policy::GaussianPolicy;
use appo_core::rng::Rng;
use qemu::{Action, Differences, Output};
use sizes::{ACT, HIDDEN, OBS};

/// A seeded, untrained policy with a non-trivial normaliser and the given action bounds.
fn seeded_blob<const O: usize, const H: usize, const A: usize>(
    seed: u64,
    bounds: ActionBounds<A>,
) -> Vec<u8> {
    let mut rng = Rng::new(seed);
    let mean = std::array::from_fn(|_| 0.5 * rng.normal());
    let std = std::array::from_fn(|_| 0.5 + 1.5 * rng.uniform());
    let deployed = Deployed::<O, H, A> {
        normalizer: Normalizer {
            mean,
            std,
            clip: 5.0,
        },
        policy: GaussianPolicy {
            mean: Mlp::init(Init::KaimingUniform, 1.0, &mut rng),
            log_std: [-0.5; A],
        },
        bounds,
    };
    let mut bytes = vec![0; Deployed::<O, H, A>::LEN];
    deployed
        .encode(&mut bytes)
        .expect("buffer sized by Deployed::LEN");
    bytes
}

/// Builds the firmware for `blob`, runs it in QEMU and compares everything it prints with the
/// host. Returns the host's actions, for coverage checks.
fn deploy_and_compare(blob_path: Option<&Path>, bytes: &[u8], name: &str) -> Vec<Action> {
    let image = qemu::build(blob_path, name).unwrap_or_else(|e| panic!("firmware build:\n{}", e.0));
    let run = qemu::run(&image);
    let output = Output::parse(&run.stdout).unwrap_or_else(|e| panic!("{e}\n{}", run.stdout));
    let mut diff = Differences::default();
    diff.check("QEMU exit code", run.code, Some(0));
    diff.check("output complete (`end` line)", output.complete, true);

    let field = |map: &std::collections::BTreeMap<String, String>, key: &str| map.get(key).cloned();
    diff.check(
        "header obs",
        field(&output.header, "obs"),
        Some(OBS.to_string()),
    );
    diff.check(
        "header hidden",
        field(&output.header, "hidden"),
        Some(HIDDEN.to_string()),
    );
    diff.check(
        "header act",
        field(&output.header, "act"),
        Some(ACT.to_string()),
    );
    diff.check(
        "blob bytes",
        field(&output.blob, "bytes"),
        Some(bytes.len().to_string()),
    );
    diff.check(
        "blob crc32",
        field(&output.blob, "crc32"),
        Some(format!("{:08x}", crc32(&bytes[..bytes.len() - 4]))),
    );

    let deployed = blob::decode::<OBS, HIDDEN, ACT>(bytes).expect("the blob decodes on the host");
    let mut host_actions = Vec::new();
    diff.check("probe count", output.actions.len(), probe::COUNT);
    for k in 0..probe::COUNT {
        let obs = probe::observation::<OBS>(k);
        let obs_bits: Vec<u32> = obs.iter().map(|v| v.to_bits()).collect();
        diff.check(
            format_args!("obs {k}"),
            output.observations.get(&k),
            Some(&obs_bits),
        );
        let host = match deployed.act(&obs) {
            Ok(action) => Action::Bits(action.iter().map(|v| v.to_bits()).collect()),
            Err(e) => Action::Error(e.to_string()),
        };
        diff.check(format_args!("act {k}"), output.actions.get(&k), Some(&host));
        host_actions.push(host);
    }

    let report = learn::run().expect("the learning run succeeds on the host");
    diff.check("learn iterations", output.learn.len(), learn::ITERATIONS);
    for (i, it) in report.iterations.iter().enumerate() {
        let device = output.learn.get(&i);
        let bits = |key: &str| device.and_then(|d| d.get(key)).cloned();
        diff.check(
            format_args!("learn {i} return"),
            bits("return"),
            Some(hex(it.episode_return)),
        );
        diff.check(
            format_args!("learn {i} cost"),
            bits("cost"),
            Some(hex(it.episode_cost)),
        );
        diff.check(
            format_args!("learn {i} lambda"),
            bits("lambda"),
            Some(hex(it.lambda)),
        );
        diff.check(
            format_args!("learn {i} sigma"),
            bits("sigma"),
            Some(hex(it.sigma)),
        );
        diff.check(
            format_args!("learn {i} epochs"),
            bits("epochs"),
            Some(it.epochs.to_string()),
        );
    }
    diff.check("weight digest", output.digest, Some(report.digest));
    diff.assert_none(&run);
    host_actions
}

fn hex(value: f32) -> String {
    format!("{:08x}", value.to_bits())
}

#[test]
fn firmware_in_qemu_matches_the_host_bit_for_bit() {
    // Tight, asymmetric bounds so that some actions are clamped and some are not.
    let bounds = ActionBounds {
        low: [-0.3, -0.1],
        high: [0.2, 0.6],
    };
    let bytes = seeded_blob::<OBS, HIDDEN, ACT>(7, bounds);
    let path = qemu::scratch_dir().join("seeded-7.blob");
    fs::write(&path, &bytes).expect("write the test blob");
    let actions = deploy_and_compare(Some(&path), &bytes, "seeded-7");

    let values: Vec<f32> = actions
        .iter()
        .filter_map(|a| match a {
            Action::Bits(bits) => Some(bits.iter().map(|&b| f32::from_bits(b))),
            Action::Error(_) => None,
        })
        .flatten()
        .collect();
    let clamped = |v: &f32| bounds.low.contains(v) || bounds.high.contains(v);
    assert!(
        values.iter().any(clamped),
        "no probe reaches an action bound: {values:?}"
    );
    assert!(
        !values.iter().all(clamped),
        "every probe is clamped: {values:?}"
    );
    assert!(
        actions.iter().any(|a| matches!(a, Action::Error(_))),
        "no probe is refused"
    );
}

#[test]
fn committed_default_blob_runs_in_qemu() {
    let bytes = fs::read(qemu::firmware_dir().join("policy.blob")).expect("read policy.blob");
    deploy_and_compare(None, &bytes, "default");
}

#[test]
fn blob_of_another_size_or_damaged_fails_the_firmware_build() {
    let dir = qemu::scratch_dir();
    let narrow = seeded_blob::<OBS, 16, ACT>(3, ActionBounds::symmetric(1.0));
    let narrow_path = dir.join("hidden-16.blob");
    fs::write(&narrow_path, &narrow).expect("write the narrow blob");
    let err =
        qemu::build(Some(&narrow_path), "hidden-16").expect_err("a 16-wide blob must not build");
    let want = format!("blob hidden width is 16, the network expects {HIDDEN}");
    assert!(
        err.0.contains(&want),
        "the build error does not say `{want}`:\n{}",
        err.0
    );

    let mut damaged = seeded_blob::<OBS, HIDDEN, ACT>(3, ActionBounds::symmetric(1.0));
    damaged[100] ^= 0x40;
    let damaged_path = dir.join("damaged.blob");
    fs::write(&damaged_path, &damaged).expect("write the damaged blob");
    let err =
        qemu::build(Some(&damaged_path), "damaged").expect_err("a damaged blob must not build");
    assert!(
        err.0.contains("checksum mismatch"),
        "the build error names no checksum:\n{}",
        err.0
    );
}

/// Rewrites the blobs the firmware embeds when `APPO_BLOB` is unset, `policy.blob` and (for the
/// `hidden-16` feature) `policy-hidden16.blob`: seeded, untrained policies, until trained ones are
/// exported there.
/// `cargo test -p appo-tests --test qemu_deployment -- --ignored write_default_blobs`
#[test]
#[ignore = "writes firmware-example/policy.blob and policy-hidden16.blob"]
fn write_default_blobs() {
    let bounds = ActionBounds::symmetric(1.0);
    let dir = qemu::firmware_dir();
    fs::write(
        dir.join("policy.blob"),
        seeded_blob::<OBS, HIDDEN, ACT>(2023, bounds),
    )
    .expect("write policy.blob");
    fs::write(
        dir.join("policy-hidden16.blob"),
        seeded_blob::<OBS, 16, ACT>(2023, bounds),
    )
    .expect("write policy-hidden16.blob");
}
