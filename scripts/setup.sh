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

# --- system packages ---------------------------------------------------------------
# Installed through apt-get when run as root (the fresh-machine promise); otherwise the
# one command to run is printed. Each line: package, required or optional, and why.
# A required package that cannot be installed stops the set-up; an optional one is
# reported with the feature that will be missing.
sys_pkgs=(
  "libusb-1.0-0 required Open3D's Linux wheel links it"
  "libgl1 required OpenCV's wheel (with the contrib modules) links libGL"
  "libgomp1 required OpenMP runtime of Open3D and libigl"
  "gir1.2-aravis-0.8 optional Aravis (GigE/USB3 Vision) camera back-end"
  "libgirepository1.0-dev optional building PyGObject for the Aravis back-end"
  "libcairo2-dev optional building PyGObject for the Aravis back-end"
  "pkg-config optional finding GObject introspection for the Aravis back-end"
  "iproute2 optional the network-namespace tests of the GigE back-end"
)
if [ "$(uname -s)" = Linux ] && command -v dpkg-query >/dev/null 2>&1; then
  missing=(); missing_required=()
  for line in "${sys_pkgs[@]}"; do
    read -r p kind why <<<"$line"
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$p"); [ "$kind" = required ] && missing_required+=("$p")
      log "system package $p ($kind): $why"
    fi
  done
  if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
      log "installing system packages: ${missing[*]}"
      export DEBIAN_FRONTEND=noninteractive
      apt-get update -q >/dev/null || log "apt-get update failed; trying the install with the old package lists"
      if ! apt-get install -y -q --no-install-recommends "${missing[@]}" >/tmp/studiocap-apt.log 2>&1; then
        log "apt-get install failed (log: /tmp/studiocap-apt.log)"
        for p in "${missing[@]}"; do
          apt-get install -y -q --no-install-recommends "$p" >>/tmp/studiocap-apt.log 2>&1 || {
            case " ${missing_required[*]} " in
              *" $p "*) log "required system package $p could not be installed"; exit 1 ;;
              *) log "optional system package $p could not be installed; its feature is unavailable" ;;
            esac; }
        done
      fi
    else
      log "system packages missing: ${missing[*]}"
      log "run: sudo apt-get install -y ${missing[*]}"
      [ ${#missing_required[@]} -eq 0 ] || exit 1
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
extras="test,bench,keypoints,gentl,v4l2,video"
# The Aravis back-end needs PyGObject, which builds against the system's
# girepository-1.0 (3.51+ needs girepository-2.0, which Debian 12 lacks).
if pkg-config --exists gobject-introspection-1.0 cairo 2>/dev/null; then extras="$extras,aravis"; fi
# One cv2 in the environment: an environment made before studiocap required the GUI
# build of OpenCV (which mediapipe and aniposelib name) still has the headless one.
.venv/bin/python -m pip uninstall -q -y opencv-contrib-python-headless opencv-python-headless 2>/dev/null || true
pip install -e ".[${extras}]"
.venv/bin/python -m pip check || { log "pip check failed (above)"; exit 1; }
echo "$stamp_want" > .venv/.studiocap-stamp
log "ready: .venv/bin/studiocap"
