#!/usr/bin/env bash
# Installs what is missing, builds Release into build/ (warnings are errors; every optional
# part that is installed is built), and runs every test with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
launcher=()
if command -v ccache >/dev/null 2>&1; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTIDAL_WERROR=ON "${launcher[@]}"
cmake --build build
ctest --test-dir build --output-on-failure -j2
