#!/usr/bin/env bash
# Quick start 2 (and CI): install packages, build, run every test.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
bash scripts/setup.sh
t_setup=$(date +%s)
bash scripts/build.sh
t_build=$(date +%s)
cd build
ctest --output-on-failure -j 2 "$@"
t_end=$(date +%s)
echo "timing: setup $((t_setup - start)) s, build $((t_build - t_setup)) s, tests $((t_end - t_build)) s"
