#!/usr/bin/env bash
# Installs every Debian 12 package tunnelsam needs (run as root on a fresh machine).
# Idempotent: packages already present are skipped by apt.
set -euo pipefail
# libopenblas0-serial: Debian's libceres3 pulls in ATLAS (a generic build) as the BLAS/LAPACK
# alternative; single-threaded OpenBLAS (priority 90 > 35) takes it over, which makes the
# window's Ceres / CHOLMOD solve ~1 ms a scan faster (docs/ESTIMATOR.md, "Latency").
PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libceres-dev libsuitesparse-dev liblapack-dev libgoogle-glog-dev libgflags-dev
  libopenblas0-serial
  libpcl-dev libopencv-dev libapriltag-dev
  libyaml-cpp-dev libcli11-dev nlohmann-json3-dev libfmt-dev libspdlog-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libopenmpi-dev
  librosbag-storage-dev libroscpp-core-dev librcpputils-dev librcutils-dev
  libament-index-cpp-dev libclass-loader-dev libbz2-dev
  python3-matplotlib python3-numpy
)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  if [[ $(id -u) -ne 0 ]]; then
    echo "setup.sh: need root to install: ${missing[*]}" >&2
    exit 1
  fi
  echo "setup.sh: installing ${#missing[@]} packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
  echo "setup.sh: all ${#PACKAGES[@]} packages present"
fi
