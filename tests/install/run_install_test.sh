#!/usr/bin/env bash
# Installs the build tree into a temporary prefix, builds tests/install/consumer against it
# with find_package(tunnelsam), and runs the consumer.
set -euo pipefail
build_dir=$1
src_dir=$2
work=$(mktemp -d /tmp/tunnelsam_install.XXXXXX)
trap 'rm -rf "$work"' EXIT
cmake --install "$build_dir" --prefix "$work/prefix" > "$work/install.log"
test -f "$work/prefix/lib/cmake/tunnelsam/tunnelsamConfig.cmake"
test -x "$work/prefix/bin/tunnelsam"
"$work/prefix/bin/tunnelsam" --version
cmake -S "$src_dir/tests/install/consumer" -B "$work/consumer" -DCMAKE_PREFIX_PATH="$work/prefix" \
  -DCMAKE_BUILD_TYPE=Release > "$work/configure.log"
cmake --build "$work/consumer" -j2 > "$work/build.log"
"$work/consumer/consumer"
