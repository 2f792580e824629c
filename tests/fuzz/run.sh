#!/usr/bin/env bash
# Builds the libFuzzer targets with Clang in BUILD (default build-fuzz) and runs each for
# SECONDS (default 30), from its seed corpus (tests/fuzz/corpus/<parser>, checked in) and what
# earlier runs in BUILD found. A crash, a leak, a timeout or running out of memory fails;
# libFuzzer leaves the input in BUILD/crash-* (run the target on it to see it again).
# Prints each target's executions.      Usage: bash tests/fuzz/run.sh [BUILD [SECONDS]]
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:-build-fuzz}
seconds=${2:-30}
launcher=()
if command -v ccache >/dev/null 2>&1; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi

# The parts no target needs are left out, which keeps the configuration and build short.
parts=()
for part in GL HID V4L2 MODBUS DICOM PEERS; do parts+=(-DTIDAL_$part=OFF); done
mkdir -p "$build"
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER=clang++ -DTIDAL_BENCH=OFF -DTIDAL_WERROR=ON "${parts[@]}" "${launcher[@]}" \
  >"$build/configure.log" || { cat "$build/configure.log"; exit 1; }

# target and the seed folder it starts from
targets=(volume_files_fuzz:volume_files mcap_reader_fuzz:mcap mcap_recover_fuzz:mcap
         msg_parser_fuzz:msg_parser spirometry_config_fuzz:spirometry_config
         igtlink_incoming_fuzz:igtlink_incoming)
cmake --build "$build" --target "${targets[@]%%:*}"

for entry in "${targets[@]}"; do
  target=${entry%%:*}
  seeds=(tests/fuzz/corpus/${entry#*:})
  if [ "$target" = msg_parser_fuzz ]; then seeds+=(messages); fi
  corpus=$build/corpus/$target
  mkdir -p "$corpus"
  log=$build/$target.log
  if ! "$build/bin/$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
      -print_final_stats=1 -artifact_prefix="$build/" "$corpus" "${seeds[@]}" >"$log" 2>&1; then
    tail -n 60 "$log"
    echo "$target: FAILED (the input is in $build/crash-*, leak-*, timeout-* or oom-*)"
    exit 1
  fi
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
  echo "$target: $runs executions in $seconds s, corpus $(ls "$corpus" | wc -l) inputs"
done
