#!/usr/bin/env bash
# The main job. Installs what is missing, builds Release into build/, and runs the most
# complete pipeline that exists today on this machine's shared memory: a breathing surrogate
# published at 50 Hz on /breathing/surrogate, read back by the topic tools, and the bus
# latency benchmark. Results go to out/; the summary at the end lists them.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build

out=out
mkdir -p "$out"
rm -f "$out"/*
export TIDAL_DOMAIN="station-$$"
tidal=build/bin/tidal

echo "== publishing a breathing surrogate on /breathing/surrogate (50 Hz, 5 s)"
"$tidal" topic pub /breathing/surrogate SurrogateSample \
  '{"volume_ml": 250.0, "flow_ml_s": 120.0, "source": "sim"}' \
  --rate 50 -n 250 &
publisher=$!
trap 'kill $publisher 2>/dev/null || true; "$tidal" doctor --clean >/dev/null 2>&1 || true' EXIT

"$tidal" topic echo /breathing/surrogate -n 3 --json --wait 5 >"$out/surrogate.jsonl"
"$tidal" topic list --json >"$out/topics.json"
"$tidal" topic info /breathing/surrogate >"$out/topic-info.txt"
"$tidal" topic hz /breathing/surrogate --duration 2.5 --json >"$out/surrogate-rate.jsonl"
wait $publisher

echo "== bus latency benchmark (quick)"
build/bin/bus_latency --quick | tee "$out/bus_latency.txt"

"$tidal" doctor >"$out/doctor.txt"

echo
echo "== summary"
echo "surrogate samples read back: $(wc -l <"$out/surrogate.jsonl") (first: $(head -n 1 "$out/surrogate.jsonl" | cut -c 1-160))"
echo "measured rate: $(tail -n 1 "$out/surrogate-rate.jsonl")"
echo "shared memory afterwards: $(cat "$out/doctor.txt")"
echo "files:"
for f in "$out"/*; do printf '  %s (%s bytes)\n' "$f" "$(stat -c %s "$f")"; done
