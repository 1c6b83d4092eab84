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
  "nodejs optional runs the Khronos glTF validator in the export tests"
  "npm optional fetches gltf-validator and three.js (studiocap view) from the npm registry"
  "chromium optional the headless-browser test of the studiocap view page"
)
if [ "$(uname -s)" = Linux ] && command -v dpkg-query >/dev/null 2>&1; then
  missing=(); missing_required=()
  for line in "${sys_pkgs[@]}"; do
    read -r p kind why <<<"$line"
    # node and npm often come from elsewhere (nodesource, nvm: their nodejs conflicts
    # with Debian's npm package); the command is what counts
    case "$p" in nodejs) command -v node >/dev/null 2>&1 && continue ;; npm) command -v npm >/dev/null 2>&1 && continue ;; esac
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
extras="test,bench,keypoints,gentl,v4l2,video,export"
# The Aravis back-end needs PyGObject, which builds against the system's
# girepository-1.0 (3.51+ needs girepository-2.0, which Debian 12 lacks).
if pkg-config --exists gobject-introspection-1.0 cairo 2>/dev/null; then extras="$extras,aravis"; fi
# One cv2 in the environment: an environment made before studiocap required the GUI
# build of OpenCV (which mediapipe and aniposelib name) still has the headless one.
.venv/bin/python -m pip uninstall -q -y opencv-contrib-python-headless opencv-python-headless 2>/dev/null || true
pip install -e ".[${extras}]"
# Alembic export (optional): alembic3d has binary wheels for some Pythons only.
pip install -e ".[alembic]" || log "alembic3d did not install on this Python; 'studiocap export --format abc' is unavailable"
# npm packages of the exporters, into .venv/node/node_modules (studiocap.export.viewer
# and the tests look there): the glTF validator, and three.js r147, the last release
# with classic-script builds, which work from file:// pages.
if command -v npm >/dev/null 2>&1; then
  mkdir -p .venv/node
  npm install --prefix .venv/node --no-audit --no-fund --loglevel=error gltf-validator@2.0.0-dev.3.10 three@0.147.0 >/dev/null \
    || log "npm install of gltf-validator and three failed; 'studiocap view' and the glTF validator test are unavailable"
else
  log "npm not found: 'studiocap view' and the glTF validator test are unavailable"
fi
.venv/bin/python -m pip check || { log "pip check failed (above)"; exit 1; }
echo "$stamp_want" > .venv/.studiocap-stamp
log "ready: .venv/bin/studiocap"
