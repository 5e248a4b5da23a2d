#!/usr/bin/env bash
# test.sh: the whole test suite. Sets up, builds and runs the Check suites
# (CTest) in a normal build and in an AddressSanitizer + UBSan build (which
# adds the out-of-memory test, CTest oom), after the include rules of
# docs/architecture.md (scripts/check_includes.sh), then builds the libFuzzer
# harnesses with clang and runs each for a short fixed number of executions
# on its seeds and regression inputs (tests/fuzz, docs/hardening.md).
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

echo "== build the fuzz harnesses (clang, libFuzzer, ASan + UBSan)"
scripts/setup.sh build-fuzz -DMOCAP_FUZZ=ON -DMOCAP_WERROR=ON
echo "== fuzz smoke runs (each harness, a fixed number of executions)"
ctest --test-dir build-fuzz --output-on-failure -j2
