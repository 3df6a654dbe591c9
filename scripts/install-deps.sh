#!/usr/bin/env bash
# Installs, from Debian 12 / Raspberry Pi OS bookworm packages, whatever egoflow needs that is missing.
# Nothing is downloaded at configure or build time; this script is the only install step.
set -euo pipefail
pkgs=(build-essential cmake pkg-config git
      libeigen3-dev catch2 libcli11-dev libbenchmark-dev
      libopencv-dev libgpiod-dev
      libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libx264-dev
      linux-libc-dev python3-matplotlib clang libclang-rt-14-dev clang-format)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all packages present"
  exit 0
fi
echo "install-deps: installing ${missing[*]}"
sudo_cmd=()
[ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
