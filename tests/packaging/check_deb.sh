#!/bin/sh
# The Debian packages: builds them with CPack, checks their control data and contents, and runs
# the packaged tool unpacked (dpkg-deb -x, no root, no chroot) on the sample.
# Usage: check_deb.sh BUILD_DIR SAMPLE_DIR WORK_DIR
set -eu
build=$1 sample=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
cpack --config "$build/CPackConfig.cmake" -G DEB -B "$work" >"$work/cpack.log" 2>&1 || { cat "$work/cpack.log"; exit 1; }
tool_deb=$(ls "$work"/egoflow_*.deb) dev_deb=$(ls "$work"/libegoflow-dev_*.deb)
arch=$(dpkg --print-architecture)
info=$(dpkg-deb -I "$tool_deb")
for want in "Package: egoflow" "Architecture: $arch" "libavcodec" "libopencv-core" "libstdc++6" "Recommends: python3-matplotlib"; do
  echo "$info" | grep -q "$want" || { echo "egoflow.deb control lacks '$want':"; echo "$info"; exit 1; }
done
list=$(dpkg-deb -c "$tool_deb")
for want in ./usr/bin/egoflow ./usr/bin/egoflow-pi.sh ./usr/lib/egoflow/egoflow_h264_plugin.so ./usr/share/egoflow/plot.py \
            ./usr/lib/systemd/system/egoflow.service ./usr/share/egoflow/config/egoflow.yaml; do
  echo "$list" | grep -q " $want\$" || { echo "egoflow.deb lacks $want"; exit 1; }
done
dev=$(dpkg-deb -c "$dev_deb")
for want in ./usr/include/egoflow/egoflow.hpp ./usr/lib/cmake/egoflow/egoflowConfig.cmake ./usr/lib/pkgconfig/egoflow.pc \
            ./usr/include/egoflow/runtime/pipeline.hpp ./usr/include/egoflow/core/pipeline/ego_motion.hpp; do
  echo "$dev" | grep -q " $want\$" || { echo "libegoflow-dev.deb lacks $want"; exit 1; }
done
dpkg-deb -I "$dev_deb" | grep -q "Depends: libeigen3-dev" || { echo "libegoflow-dev: no Eigen dependency"; exit 1; }
dpkg-deb --fsys-tarfile "$tool_deb" | tar -xO ./usr/lib/systemd/system/egoflow.service | grep -q "ExecStart=/usr/bin/egoflow-pi.sh" ||
  { echo "the packaged unit does not start /usr/bin/egoflow-pi.sh"; exit 1; }
dpkg-deb -x "$tool_deb" "$work/root"
out=$("$work/root/usr/bin/egoflow" replay "$sample" --source h264 -q)
echo "$out" | grep -q "| sample | 599 | 599 |" || { echo "packaged tool: unexpected output: $out"; exit 1; }
# The Python module, where the build made one: in the interpreter's dist-packages, with its stubs,
# importable from the unpacked tree and equal to the packaged tool's replay.
py=""
if echo "$list" | grep -q " ./usr/lib/python3/dist-packages/egoflow\.cpython-.*\.so\$"; then
  echo "$list" | grep -q " ./usr/lib/python3/dist-packages/egoflow.pyi\$" || { echo "egoflow.deb: the module without its stubs"; exit 1; }
  echo "$info" | grep -q "python3-numpy" || { echo "egoflow.deb: the module without python3-numpy in Recommends"; exit 1; }
  n=$(PYTHONPATH="$work/root/usr/lib/python3/dist-packages" /usr/bin/python3 -c \
      "import sys, egoflow; print(int(egoflow.replay(sys.argv[1])['valid'].sum()))" "$sample")
  [ "$n" = 599 ] || { echo "packaged Python module: replay gave '$n' valid estimates, expected 599"; exit 1; }
  py="; its Python module imports and replays"
fi
echo "packages: $(basename "$tool_deb") $(basename "$dev_deb"); the packaged tool replays the sample$py"
