//! Chooses the memory layout and the policy blob, and refuses, at build time, a blob that the
//! firmware's network cannot run: wrong sizes, bad checksum, non-finite weights.
//!
//! - Blob: the file named by `APPO_BLOB` (absolute, or relative to this directory), else the
//!   committed `policy.blob` (`policy-hidden16.blob` with the `hidden-16` feature). Its path
//!   reaches `main.rs` as `APPO_BLOB_PATH` for `include_bytes!`.
//! - Memory: `memory-nrf52840.x` with the `nrf52840` feature, else `memory-mps2-an386.x` (QEMU),
//!   copied to `OUT_DIR/memory.x`, which cortex-m-rt's `link.x` includes.

use std::env;
use std::fs;
use std::path::PathBuf;

include!("src/sizes.rs");

fn main() {
    let manifest_dir = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let out_dir = PathBuf::from(env::var_os("OUT_DIR").expect("set by cargo"));

    let memory = if env::var_os("CARGO_FEATURE_NRF52840").is_some() {
        "memory-nrf52840.x"
    } else {
        "memory-mps2-an386.x"
    };
    if let Err(e) = fs::copy(manifest_dir.join(memory), out_dir.join("memory.x")) {
        println!("cargo::error=cannot copy {memory} into OUT_DIR: {e}");
        return;
    }
    println!("cargo::rustc-link-search={}", out_dir.display());
    println!("cargo::rerun-if-changed=memory-mps2-an386.x");
    println!("cargo::rerun-if-changed=memory-nrf52840.x");

    println!("cargo::rerun-if-env-changed=APPO_BLOB");
    let default_blob = if env::var_os("CARGO_FEATURE_HIDDEN_16").is_some() {
        "policy-hidden16.blob"
    } else {
        "policy.blob"
    };
    let blob = manifest_dir.join(env::var_os("APPO_BLOB").unwrap_or(default_blob.into()));
    println!("cargo::rerun-if-changed={}", blob.display());
    let bytes = match fs::read(&blob) {
        Ok(bytes) => bytes,
        Err(e) => {
            println!(
                "cargo::error=cannot read the policy blob {}: {e}",
                blob.display()
            );
            return;
        }
    };
    let check = appo_core::blob::decode::<OBS, HIDDEN, ACT>(&bytes);
    if let Err(e) = check {
        println!(
            "cargo::error=policy blob {} does not fit this firmware (obs {OBS}, hidden {HIDDEN}, \
             act {ACT}; see src/sizes.rs): {e}",
            blob.display()
        );
        return;
    }
    println!("cargo::rustc-env=APPO_BLOB_PATH={}", blob.display());
}
