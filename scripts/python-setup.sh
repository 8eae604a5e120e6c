#!/usr/bin/env bash
# Builds the Python package dac_rs (dac-py/, a maturin wheel for CPython
# >= 3.9) and installs it into a virtual environment, with numpy,
# gymnasium, pytest and tensorboard (whose reader the tests check the run's
# event files with) from PyPI.
#
#   ./scripts/python-setup.sh [--test-hooks] [VENV]   (default VENV: .venv)
#
# Then `source VENV/bin/activate` and `import dac_rs` (docs/python.md).
# --test-hooks builds in the hooks of the Python tests and of
# examples/python/benchmark.py (dac-py's `test-hooks` feature), which the
# package otherwise leaves out.
# The wheel's Rust build goes to the workspace's target/ (or
# CARGO_TARGET_DIR), beside `cargo build --release`'s: the crate graph is
# shared, so after the README's commands only pyo3, numpy and dac-py compile.
set -euo pipefail
cd "$(dirname "$0")/.."
FEATURES=()
if [ "${1:-}" = "--test-hooks" ]; then
  FEATURES=(--features test-hooks)
  shift
fi
VENV="${1:-.venv}"
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --disable-pip-version-check \
  "maturin>=1.9.4,<2" "numpy>=1.21" "gymnasium[mujoco]>=1.1" "pytest>=7" "tensorboard>=2.14" "mypy>=1.10"
WHEELS="$(mktemp -d)"
trap 'rm -rf "$WHEELS"' EXIT
# The wheel links Debian's libmujoco (scripts/setup.sh): a plain linux wheel
# for this machine, without bundling system libraries (auditwheel skip).
"$VENV/bin/maturin" build --release --quiet -m dac-py/Cargo.toml "${FEATURES[@]}" \
  --compatibility linux --auditwheel skip \
  --interpreter "$VENV/bin/python" --out "$WHEELS"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check \
  --force-reinstall --no-deps "$WHEELS"/*.whl
"$VENV/bin/python" -c "import dac_rs; print('dac_rs', dac_rs.__version__, 'installed in $VENV')"
