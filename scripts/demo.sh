#!/usr/bin/env bash
# demo.sh: the main job on the bundled default. Sets up and builds, then runs
# `mocap demo` (simulate a walk with models/lower_body.json and process it).
# Extra arguments go to `mocap demo` (see `build/bin/mocap demo --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh build
exec build/bin/mocap demo --out out/demo "$@"
