#!/usr/bin/env bash
# setup.sh: installs the Debian 12 packages libmocap needs (only those that are
# missing, so it is idempotent), then configures and builds into build/.
# Usage: scripts/setup.sh [build-dir] [extra cmake args...]
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(build-essential cmake pkg-config
          libceres-dev libgoogle-glog-dev libgflags-dev libeigen3-dev libsuitesparse-dev
          libopenblas0-openmp
          check libcjson-dev
          libplplot-dev plplot-driver-cairo
          parallel)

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

# The BLAS: OpenBLAS's OpenMP build (docs/solver.md, "Threads"). The Riccati
# back end calls it from two threads at once; the serial build has no locks
# around its buffers and gave wrong results there (docs/batch.md), and the
# OpenMP build runs single-threaded inside the back end's OpenMP threads. The
# alternatives would otherwise keep a serial OpenBLAS installed earlier. All
# three links go together: libblas.so.3 and liblapack.so.3 of one build load
# libopenblas.so.0 through its own link, and a mix fails to load.
arch=$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null || echo x86_64-linux-gnu)
for lib in libopenblas.so.0 libblas.so.3 liblapack.so.3; do
  want=/usr/lib/$arch/openblas-openmp/$lib
  now=$(update-alternatives --query "$lib-$arch" 2>/dev/null | sed -n 's/^Value: //p')
  if [ -e "$want" ] && [ "$now" != "$want" ]; then
    echo "setup: $lib -> $want"
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO update-alternatives --set "$lib-$arch" "$want" >/dev/null
  fi
done

BUILD=${1:-build}
shift || true
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" >/dev/null
cmake --build "$BUILD" -j"$(nproc)"
