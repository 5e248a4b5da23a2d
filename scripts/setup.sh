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
          libopenblas0-serial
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

BUILD=${1:-build}
shift || true
COMPILERS=()
[ $FUZZ -eq 1 ] && COMPILERS=(-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DMOCAP_BUILD_TESTS=OFF
                              -DMOCAP_BUILD_BENCH=OFF -DMOCAP_BUILD_APPS=OFF)
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo "${COMPILERS[@]}" "$@" >/dev/null
cmake --build "$BUILD" -j"$(nproc)"
