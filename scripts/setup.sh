#!/usr/bin/env bash
# Installs the system packages (MuJoCo 2.2.2, unzip, Slurm and munge, Mesa's
# headless OpenGL and ffmpeg for `dac render`, pip, and Python's venv and
# shared library where Debian's python3 is the interpreter) and fetches the hash-pinned DMC model files. Idempotent and quick when done.
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=""
if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi
missing=()
dpkg -s libmujoco-dev >/dev/null 2>&1 || missing+=(libmujoco-dev)
command -v unzip >/dev/null 2>&1 || missing+=(unzip)
# Slurm (Debian's slurm-wlm parts) and munge, for scripts/slurm-local.sh and
# the one-node cluster of dac-cli/tests/slurm_local.rs.
for p in slurmctld slurmd slurm-client munge; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
# Headless OpenGL for MuJoCo's renderer (dac-env/src/gl.rs loads them at run
# time): EGL through glvnd with Mesa's EGL and its llvmpipe software
# rasteriser, and OSMesa as the fallback.
for p in libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if ! command -v pip >/dev/null 2>&1 && ! python3 -m pip --version >/dev/null 2>&1; then
  missing+=(python3-pip)
fi
# Python for the dac_rs package (scripts/python-setup.sh, dac-py): venv, and
# the shared libpython that PyO3 links into dac-py's Rust build. Only for
# Debian's own python3 (an interpreter of pyenv or conda brings its own).
if ! command -v python3 >/dev/null 2>&1; then
  missing+=(python3 python3-venv python3-dev)
elif [ "$(command -v python3)" = /usr/bin/python3 ]; then
  dpkg -s python3-venv >/dev/null 2>&1 || missing+=(python3-venv)
  dpkg -s python3-dev >/dev/null 2>&1 || missing+=(python3-dev)
fi
if [ "${#missing[@]}" -gt 0 ]; then
  echo "installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi
# ffmpeg for `dac render --out FILE.mp4` (optional for users; installed
# here so that CI runs the MP4 test), without its recommended extras.
if ! command -v ffmpeg >/dev/null 2>&1; then
  echo "installing ffmpeg"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends ffmpeg >/dev/null
fi
./scripts/fetch-dmc-models.sh
