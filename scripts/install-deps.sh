#!/usr/bin/env bash
# Installs, from Debian 12 / Raspberry Pi OS bookworm packages, whatever egoflow needs that is missing.
# Nothing is downloaded at configure or build time; this script is the only install step.
set -euo pipefail
pkgs=(build-essential cmake pkg-config git
      libeigen3-dev catch2 libcli11-dev libbenchmark-dev libyaml-cpp-dev nettle-dev
      libopencv-dev libgpiod-dev
      libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libx264-dev
      linux-libc-dev python3-matplotlib clang libclang-rt-14-dev clang-format
      pybind11-dev python3-dev python3-numpy python3-pytest)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# Node.js runs the tests' independent MAVLink implementation (node-mavlink from npm). A machine
# that has node and npm already (e.g. NodeSource's nodejs, which bundles npm) keeps its own.
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  missing+=(nodejs npm)
fi
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all packages present"
else
  echo "install-deps: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
# node-mavlink, pinned, into the user's cache (where CMake's EGOFLOW_NODE_MODULES looks by default).
node_dir="${XDG_CACHE_HOME:-$HOME/.cache}/egoflow/node"
if [ ! -f "$node_dir/node_modules/node-mavlink/package.json" ]; then
  echo "install-deps: npm install node-mavlink@2.3.0 into $node_dir"
  mkdir -p "$node_dir"
  npm install --silent --no-audit --no-fund --prefix "$node_dir" node-mavlink@2.3.0
fi
