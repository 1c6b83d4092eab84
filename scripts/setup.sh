#!/usr/bin/env bash
# Set up studiocap in a virtual environment at .venv/ in this checkout.
#
# Creates .venv if missing and reuses it while it is current (same pyproject.toml and
# same set-up script); installs the system libraries it can (as root, through apt-get)
# and otherwise prints the one command to run. Afterwards .venv/bin/studiocap is the
# command. Usage: bash scripts/setup.sh [--quiet]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
PY="${PYTHON:-python3}"
log() { printf 'setup: %s\n' "$*" >&2; }

# --- system libraries ------------------------------------------------------------
# libusb-1.0 is needed by Open3D on Linux; the Aravis typelib and the GObject
# introspection headers serve the optional Aravis camera back-end.
apt_pkgs=(libusb-1.0-0 libgl1 libgomp1 gir1.2-aravis-0.8 libgirepository1.0-dev libcairo2-dev pkg-config iproute2)
if [ "$(uname -s)" = Linux ] && command -v dpkg-query >/dev/null 2>&1; then
  missing=()
  for p in "${apt_pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
      log "installing system packages: ${missing[*]}"
      export DEBIAN_FRONTEND=noninteractive
      apt-get update -q >/dev/null || true
      apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null \
        || log "could not install ${missing[*]}; the Aravis back-end will be unavailable"
    else
      log "system packages missing: ${missing[*]}"
      log "run: sudo apt-get install -y ${missing[*]}"
    fi
  fi
fi

# --- the virtual environment ------------------------------------------------------
stamp_want="$(cat pyproject.toml scripts/setup.sh | sha256sum | cut -c1-16)-$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
if [ -x .venv/bin/python ] && [ "$(cat .venv/.studiocap-stamp 2>/dev/null)" = "$stamp_want" ]; then
  exit 0   # current
fi
[ -x .venv/bin/python ] || { log "creating .venv"; "$PY" -m venv .venv; }
pip() { .venv/bin/python -m pip --disable-pip-version-check -q "$@" 2> >(grep -v -e "is ignored: it is neither" -e BuildBackendWarning >&2); }
log "installing studiocap and its dependencies into .venv (first time: a few minutes)"
pip install --upgrade pip setuptools wheel >/dev/null
extras="test,gentl,v4l2,video"
# The Aravis back-end needs PyGObject, which builds against the system's
# girepository-1.0 (3.51+ needs girepository-2.0, which Debian 12 lacks).
if pkg-config --exists gobject-introspection-1.0 cairo 2>/dev/null; then extras="$extras,aravis"; fi
pip install -e ".[${extras}]"
# aniposelib (interoperability tests only) pins the GUI build of OpenCV and JAX; its
# code needs neither, so it is installed without them to keep one cv2 in the venv.
pip install --no-deps "aniposelib==0.8.0"
pip install numba toml tqdm pandas
# The keypoints extra: mediapipe pins the GUI OpenCV (a second cv2 over the headless one)
# and JAX; its Pose solution needs neither, so it goes in --no-deps beside the runtime
# dependencies it does import. pip check then lists those four pins as unmet, by design.
pip install --no-deps "mediapipe==0.10.14"
pip install "absl-py>=1.0" "flatbuffers>=2.0" "protobuf>=4.25.3,<5"
echo "$stamp_want" > .venv/.studiocap-stamp
log "ready: .venv/bin/studiocap"
