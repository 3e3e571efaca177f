#!/usr/bin/env bash
# Build shearbox optimised by its own profile (PGO, docs/performance.md "Profile-guided build").
#
# An instrumented build runs a short training set from the shipped scenarios at N = 10^4
# (sheared MD with an MCAP log and its replay, the ballistic gas dilute and dense, DSMC); the
# compiler then rebuilds the binary, laying out and inlining its code by how often each path
# ran. The arithmetic is untouched: the optimised binary writes the same bits as
# `cargo build --release`.
#
# Usage: bash benches/pgo.sh   (prints the absolute path of the optimised binary)
# Needs rustup (for llvm-tools) and installs cargo-pgo if it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo-pgo >/dev/null; then
    echo "pgo: installing cargo-pgo" >&2
    cargo install cargo-pgo --version "^0.3" --locked --quiet
fi
rustup component add llvm-tools >/dev/null 2>&1 ||
    { echo "pgo: needs rustup's llvm-tools (rustup component add llvm-tools)" >&2; exit 1; }

host=$(rustc -vV | sed -n 's/^host: //p')
binary="target/$host/release/shearbox"
train="target/pgo-train"

cargo pgo clean >/dev/null
cargo pgo build -- --quiet >&2
rm -rf "$train"
mkdir -p "$train"
# Each training run's output goes to its log, shown only if the run fails.
step() {
    "$binary" "$@" >"$train/log" 2>&1 || { cat "$train/log" >&2; exit 1; }
}
echo "pgo: training on the shipped scenarios" >&2
step run scenarios/quickstart.ron --set particles=10000 --set warmup=0 --set measure=10 \
    --mcap "$train/sheared.mcap" --out "$train/sheared" --quiet
step replay "$train/sheared.mcap"
step run scenarios/equilibrium.ron --set particles=10976 --set warmup=0 --set measure=10 \
    --out "$train/dense" --quiet
step run scenarios/equilibrium.ron --set particles=10976 --set volume_fraction=0.01 \
    --set warmup=0 --set measure=200 --out "$train/dilute" --quiet
step run scenarios/dsmc-ignited.ron --out "$train/dsmc" --quiet
cargo pgo optimize -- --quiet >&2
echo "$PWD/$binary"
