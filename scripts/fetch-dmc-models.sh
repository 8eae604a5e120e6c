#!/usr/bin/env bash
# Fetches the DeepMind Control Suite model files (MJCF XML + dog meshes and
# textures in dog_assets/, Apache-2.0) from the hash-pinned dm_control 1.0.9
# wheel on PyPI, into
# "${DAC_DMC_MODELS:-$HOME/.cache/dac-rs/dmc-1.0.9}".
#
# Idempotent: when the extracted files are already there (a stamp file records
# the wheel hash), it exits at once. Needs `pip` (or `python3 -m pip`) and `unzip`.
# dac-env loads models from "$DAC_DMC_MODELS/dm_control/suite/".
set -euo pipefail

VERSION="1.0.9"
SHA256="531e0bb310c62fd9e4058a295fae4f3f22a58de3e7c0e394fe08bbd8db2ba331"
WHEEL="dm_control-${VERSION}-py3-none-any.whl"
CACHE="${DAC_DMC_MODELS:-${HOME}/.cache/dac-rs/dmc-${VERSION}}"
SUITE="${CACHE}/dm_control/suite"
STAMP="${CACHE}/.complete-${SHA256}"

if [ -f "${STAMP}" ] && [ -f "${SUITE}/cheetah.xml" ] && [ -f "${SUITE}/common/materials.xml" ] \
   && [ -f "${SUITE}/dog.xml" ] && [ -d "${SUITE}/dog_assets" ]; then
  echo "DMC models already present in ${SUITE}"
  exit 0
fi

if command -v pip >/dev/null 2>&1; then
  PIP=(pip)
elif command -v python3 >/dev/null 2>&1 && python3 -m pip --version >/dev/null 2>&1; then
  PIP=(python3 -m pip)
else
  echo "error: fetch-dmc-models.sh needs pip (apt-get install python3-pip)" >&2
  exit 1
fi
if ! command -v unzip >/dev/null 2>&1; then
  echo "error: fetch-dmc-models.sh needs unzip (apt-get install unzip)" >&2
  exit 1
fi

mkdir -p "${CACHE}/wheels"
TMP="$(mktemp -d)"
trap 'rm -rf "${TMP}"' EXIT
printf 'dm_control==%s --hash=sha256:%s\n' "${VERSION}" "${SHA256}" > "${TMP}/req.txt"

if [ ! -f "${CACHE}/wheels/${WHEEL}" ] || \
   [ "$(sha256sum "${CACHE}/wheels/${WHEEL}" | cut -d' ' -f1)" != "${SHA256}" ]; then
  rm -f "${CACHE}/wheels/${WHEEL}"
  "${PIP[@]}" download --quiet --no-deps --only-binary=:all: --require-hashes \
    -r "${TMP}/req.txt" -d "${CACHE}/wheels"
fi
# pip checked the hash on download; check again here so a stale cached file fails too.
GOT="$(sha256sum "${CACHE}/wheels/${WHEEL}" | cut -d' ' -f1)"
if [ "${GOT}" != "${SHA256}" ]; then
  echo "error: ${WHEEL} has sha256 ${GOT}, expected ${SHA256}" >&2
  exit 1
fi

# Extract into a temporary folder, then move into place, so an interrupted run
# never leaves a half-filled suite folder behind a stamp.
unzip -q -o "${CACHE}/wheels/${WHEEL}" \
  'dm_control/suite/*.xml' 'dm_control/suite/dog_assets/*' \
  "dm_control-${VERSION}.dist-info/LICENSE" -d "${TMP}/x"
rm -rf "${CACHE}/dm_control" "${CACHE}/dm_control-${VERSION}.dist-info"
mv "${TMP}/x/dm_control" "${CACHE}/dm_control"
mv "${TMP}/x/dm_control-${VERSION}.dist-info" "${CACHE}/dm_control-${VERSION}.dist-info"
cp "${CACHE}/dm_control-${VERSION}.dist-info/LICENSE" "${SUITE}/LICENSE"
rm -f "${CACHE}"/.complete-*
touch "${STAMP}"
echo "DMC models (dm_control ${VERSION}) fetched into ${SUITE}"
