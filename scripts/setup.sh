#!/usr/bin/env bash
# setup.sh: installs the Debian 12 packages libmocap needs (only those that are
# missing, so it is idempotent), then configures and builds into build/.
# Usage: scripts/setup.sh [build-dir] [extra cmake args...]
# With -DMOCAP_FUZZ=ON among the arguments it also installs clang and its
# libFuzzer / sanitizer runtimes and builds with clang (tests/fuzz).
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(build-essential cmake pkg-config
          libceres-dev libgoogle-glog-dev libgflags-dev libeigen3-dev libsuitesparse-dev
          libopenblas0-openmp
          check libcjson-dev
          libplplot-dev plplot-driver-cairo
          parallel)

FUZZ=0
for a in "$@"; do [ "$a" = "-DMOCAP_FUZZ=ON" ] && FUZZ=1; done
[ $FUZZ -eq 1 ] && PACKAGES+=(clang libclang-rt-dev llvm)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# The BLAS: OpenBLAS's OpenMP build (docs/solver.md, "Threads"), which the
# alternatives select on a machine without another OpenBLAS. On a fresh
# Debian 12 the packages above bring ATLAS (libceres-dev needs
# libatlas-base-dev; priority 35), the reference BLAS (libcholmod3's first
# choice, libblas3; 10) and this one (95): libblas.so.3, liblapack.so.3 and
# libopenblas.so.0 all go to openblas-openmp in auto mode. The Riccati
# back end calls it from two threads at once; the serial build has no locks
# around its buffers and gave wrong results there (docs/batch.md), and the
# OpenMP build runs single-threaded inside the back end's OpenMP threads.
# (choice) A BLAS chosen by hand is left alone: switching it changes every
# program on the machine (an OpenMP OpenBLAS threads each call unless
# OMP_NUM_THREADS=1). With the serial one the back end runs its two parts
# one after the other; to select the OpenMP build (all three links together):
#   for l in libopenblas.so.0 libblas.so.3 liblapack.so.3; do
#     update-alternatives --set $l-x86_64-linux-gnu /usr/lib/x86_64-linux-gnu/openblas-openmp/$l; done
arch=$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null || echo x86_64-linux-gnu)
now=$(update-alternatives --query "libblas.so.3-$arch" 2>/dev/null | sed -n 's/^Value: //p')
case $now in
  */openblas-serial/*) echo "setup: the BLAS is OpenBLAS's serial build ($now): gn's two parts run one after the other (scripts/setup.sh says how to select the OpenMP build)" ;;
esac

BUILD=${1:-build}
shift || true
COMPILERS=()
[ $FUZZ -eq 1 ] && COMPILERS=(-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DMOCAP_BUILD_TESTS=OFF
                              -DMOCAP_BUILD_BENCH=OFF -DMOCAP_BUILD_APPS=OFF)
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo "${COMPILERS[@]}" "$@" >/dev/null
cmake --build "$BUILD" -j"$(nproc)"
