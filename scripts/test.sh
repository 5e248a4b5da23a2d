#!/usr/bin/env bash
# test.sh: the whole test suite. Sets up, builds and runs the Check suites
# (CTest) in a normal build and in an AddressSanitizer + UBSan build, after
# the include rules of docs/architecture.md (scripts/check_includes.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
export CK_TIMEOUT_MULTIPLIER=${CK_TIMEOUT_MULTIPLIER:-1}

echo "== include rules (docs/architecture.md)"
scripts/check_includes.sh
scripts/check_includes.sh --self-test

echo "== build (RelWithDebInfo, -Wall -Wextra -Werror)"
scripts/setup.sh build -DMOCAP_WERROR=ON
echo "== tests"
ctest --test-dir build --output-on-failure -j2

echo "== build with -fsanitize=address,undefined"
scripts/setup.sh build-asan -DMOCAP_SANITIZE=ON -DMOCAP_WERROR=ON -DMOCAP_BUILD_BENCH=OFF
echo "== tests under sanitizers"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-asan --output-on-failure -j2
