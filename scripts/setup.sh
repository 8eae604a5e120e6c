#!/usr/bin/env bash
# Installs the system packages and fetches the DMC model files (idempotent).
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=""
if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi
if ! dpkg -s libmujoco-dev >/dev/null 2>&1; then
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libmujoco-dev >/dev/null
fi
if [ -x scripts/fetch-dmc-models.sh ]; then
  ./scripts/fetch-dmc-models.sh
fi
