#!/bin/sh
# The runtime package on a clean Debian 12: a minimal bookworm root made by mmdebstrap from the
# machine's apt sources, `apt-get install ./egoflow_*.deb` inside it (apt resolves the libraries from
# the archive), then the installed tool replays the sample there. Needs root (chroot) and the
# archive; not part of ctest. The Python module is checked with python3-numpy (a Recommends) installed.
# Usage: tests/packaging/clean_install.sh EGOFLOW_DEB SAMPLE_DIR
set -eu
deb=$(readlink -f "$1") sample=$(readlink -f "$2")
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
sources=""
for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do
  [ -s "$f" ] && sources="$sources $f"
done
# shellcheck disable=SC2086
mmdebstrap --quiet --variant=apt \
  --customize-hook="copy-in $sample $deb /tmp" \
  --customize-hook='chroot "$1" sh -c "apt-get install -y -qq /tmp/egoflow_*.deb python3-numpy >/tmp/apt.log 2>&1 || { tail -20 /tmp/apt.log; exit 1; }"' \
  --customize-hook='chroot "$1" sh -c "egoflow --version && egoflow replay /tmp/sample --source h264 -q | grep \"^| sample\""' \
  --customize-hook='chroot "$1" sh -c "dpkg -s egoflow | grep -E \"^(Status|Depends|Recommends)\""' \
  --customize-hook='chroot "$1" sh -c "python3 -c \"import egoflow; print(\\\"python:\\\", int(egoflow.replay(\\\"/tmp/sample\\\")[\\\"valid\\\"].sum()), \\\"valid\\\")\""' \
  bookworm "$root/clean" $sources
echo "clean_install: $(basename "$deb") installed on a clean bookworm and replayed the sample"
