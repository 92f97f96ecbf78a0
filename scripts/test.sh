#!/usr/bin/env bash
# Runs every test of the repository: formatting, lints, the Rust tests (debug, plus a release-mode
# determinism run), then the Python client's unit tests and the integration tests against the real
# server binary, in a virtual environment of their own (.venv, created on first use).
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy (all targets, warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo test (workspace)"
cargo test --workspace

step "fuzz: each cargo-fuzz target for 20 s from the example corpus (docs/FUZZING.md)"
./scripts/fuzz.sh --seconds 20

# Each compiled copy of the kernels (OCTOPUS_SIMD caps the one that runs; a level the processor
# lacks means the widest it has), so that the copies a machine does not pick by default are
# pinned by the same trajectories as the one it does.
for level in portable avx2 avx512; do
  step "release mode, kernels at OCTOPUS_SIMD=$level: determinism, legacy agreement, golden, pruning, batches, no allocation"
  OCTOPUS_SIMD=$level cargo test --release -p octopus-sim --lib \
    --test env --test legacy_agreement --test golden --test pruning --test batch --test no_alloc
done

step "build the server binary (release)"
cargo build --release -p octopus-cli

step "python virtual environment with the client"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
# The client's install is pure Python (hatchling; no Rust build: the wheel with the server is
# scripts/build_wheel.sh). `sb3` brings torch from PyPI, which on Linux means NVIDIA's CUDA
# libraries too (about 3.5 GB to download, 5 GB installed, 26 minutes on this 2-core machine,
# docs/LEARNING.md): more than a whole test run may take. So the SB3 tests (check_env, the
# VecEnv against a manual loop, a PPO smoke run) are opt-in: OCTOPUS_TEST_SB3=1 installs it
# and runs them; without it they skip (the same-step autoreset they rely on is tested without
# SB3 in tests/test_vector_env.py and crates/octopus-server/tests/batch.rs).
# `ray` (20-35 s to install here, 250 MB, no CUDA) runs tests/test_ray.py: the vector env over Ray
# actors and sharded evaluation, on a local Ray instance the test starts (docs/SCALING.md).
extras="gym,video,test,ray,fast"
if [ "${OCTOPUS_TEST_SB3:-0}" != 0 ]; then
  extras="gym,sb3,video,test,ray,fast"
fi
.venv/bin/python -m pip install --quiet -e "clients/python[$extras]"

step "python tests (client unit tests and integration tests)"
OCTOPUS_BIN="$PWD/target/release/octopus" .venv/bin/python -m pytest -q clients/python/tests tests
