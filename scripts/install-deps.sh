#!/usr/bin/env bash
# Installs every Debian 12 package the project builds, tests and benchmarks with; with --fuzz
# also clang++ and its libFuzzer and sanitizer runtimes (scripts/fuzz.sh).
# Needs root (or sudo). Safe to re-run: apt skips what is already installed.
set -euo pipefail
packages=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev libfmt-dev
  liblapack-dev libblas-dev libslicot-dev gfortran
  coinor-libclp-dev libbz2-dev zlib1g-dev
  libtomlplusplus-dev libcli11-dev nlohmann-json3-dev
  libplplot-dev nettle-dev libnlopt-dev
  libopenmpi-dev openmpi-bin libmujoco-dev
  catch2 libbenchmark-dev
  pybind11-dev python3-dev python3-numpy python3-scipy python3-matplotlib python3-tomli-w
  librsvg2-bin
)
if [ "${1:-}" = "--fuzz" ]; then packages+=(clang libclang-rt-14-dev); fi
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
export DEBIAN_FRONTEND=noninteractive
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
