#!/usr/bin/env bash
# Installs every Debian 12 package trocar needs to build, test and run.
# The README, .ci/run and the Dockerfile all call this one list, so a missing
# package fails CI and not a user. Idempotent; needs root (or sudo).
set -euo pipefail

build_pkgs=(
  build-essential cmake ninja-build pkg-config ccache git
  libeigen3-dev libopencv-dev libceres-dev libspdlog-dev libfmt-dev libyaml-cpp-dev
  libsdbus-c++-dev libusb-1.0-0-dev libsystemd-dev libjpeg-dev
  libgtest-dev libgmock-dev libbenchmark-dev
)
# Test-only peers and tools: the independent OpenIGTLink client, the BlueZ
# look-alike, plotting, systemd unit verification.
test_pkgs=(
  libopenigtlink-dev python3 python3-numpy python3-matplotlib python3-dbusmock dbus
  systemd clang libclang-rt-14-dev
)

want=("${build_pkgs[@]}")
[ "${1:-}" = "--build-only" ] || want+=("${test_pkgs[@]}")

missing=()
for p in "${want[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && { echo "install-deps: all ${#want[@]} packages present"; exit 0; }

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
