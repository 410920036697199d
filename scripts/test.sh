#!/usr/bin/env bash
# The whole test suite, as a new user (and CI) runs it: installs what it needs, then checks
# formatting, lints, the core's no_std build for the Cortex-M4F, and runs every test — the core's
# unit and learning tests, burn's autodiff oracle, the host tasks and CLI, and the firmware in QEMU.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup-test-deps.sh
for component in rustfmt clippy; do
    rustup component list --installed | grep -q "^$component" || rustup component add "$component"
done

echo "== format"
cargo fmt --all --check
(cd firmware-example && cargo fmt --check)

echo "== lints"
cargo clippy --workspace --all-targets -- -D warnings
(cd firmware-example && cargo clippy --release -- -D warnings)

echo "== no_std core for thumbv7em-none-eabihf"
cargo build -p appo-core --target thumbv7em-none-eabihf

echo "== tests"
cargo test --workspace
