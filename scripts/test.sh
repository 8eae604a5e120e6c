#!/usr/bin/env bash
# The project's test command: every crate's tests, release mode (the learning
# tests train real agents and need optimised code).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --release
