#!/usr/bin/env bash
# Mutation proof for DAC's tests: applies each single-line (or few-line)
# mutation of dac-core in scripts/mutation_check.py, runs the fast test
# subset and requires a red test for each. Not part of CI; a few minutes on
# a built tree. Usage: scripts/mutation-check.sh [--check] [NAME_SUBSTRING ...]
set -euo pipefail
cd "$(dirname "$0")/.."
exec python3 scripts/mutation_check.py "$@"
