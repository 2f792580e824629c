#!/usr/bin/env bash
# The main job. Installs what is missing, builds Release into build/, and runs the whole
# training station on the built-in phantom patient with simulated devices, headless:
#   1. `tidal launch launch/stations/demo.toml` (docs/station.md): its tasks make the phantom
#      patients (SIZE³: 14 breathing phases of patient A, a breath-hold CT of patient B, the true
#      motion of both), build patient A's reference motion model from its 4D CT and transfer it to
#      patient B (ψ⁻¹∘φ∘ψ); then the station runs for DURATION seconds: B's spirometer (a Modbus
#      TCP device emulator playing B's breathing trace) -> tidal-spirometry -> tidal-model (B's
#      field, 64³) -> tidal-haptics (a scripted needle pushed into B's liver at 1 kHz) and
#      tidal-render (offscreen, side-by-side stereo frames), all recorded by tidal record;
#   2. both models scored against the true motion and labels (tidal model eval), B warped to a
#      breathing state;
#   3. `tidal launch launch/stations/replay.toml`: the recorded breathing played through a fresh
#      model service, and its field digests compared with the live run's, bit for bit;
#   4. the bus latency benchmark (quick), and a summary.
# Results go to out/; the summary at the end lists them.
#
#   bash scripts/station.sh [--size N] [--duration S]   phantom grid, default 96 (128 takes about
#                                                        10 minutes more); station run, default 30 s
set -euo pipefail
size=96
duration=30
while [ $# -gt 0 ]; do
  case "$1" in
    --size) size="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    *) echo "usage: bash scripts/station.sh [--size N] [--duration S]" >&2; exit 2 ;;
  esac
done
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
launcher=()
if command -v ccache >/dev/null 2>&1; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTIDAL_WERROR=ON "${launcher[@]}" >/dev/null
cmake --build build

out=out
rm -rf "$out"
mkdir -p "$out"
export TIDAL_DOMAIN="station-$$"
tidal=build/bin/tidal
trap '"$tidal" doctor --clean >/dev/null 2>&1 || true' EXIT
# The field's first free TCP port for the emulated spirometer (another station may hold 5502).
port=$(for p in $(seq 5502 5600); do (exec 3<>/dev/tcp/127.0.0.1/$p) 2>/dev/null || { echo $p; break; }; done)

started=$SECONDS
echo "== the demo station (launch/stations/demo.toml, ${duration} s): phantom ${size}³, models, then"
echo "   spirometer -> tidal-spirometry -> tidal-model -> tidal-haptics + tidal-render, tidal record"
"$tidal" launch launch/stations/demo.toml out="$out" size="$size" port="$port" \
  --duration "$duration" --run-dir "$out/station-run" --lines
station_seconds=$((SECONDS - started))
live="$out/station-run/station.mcap"

frames="$out/station-run/frames"  # tidal-render's PNG frames, and frames.mp4 where ffmpeg is

echo "== evaluation against the true motion and labels"
a="$out/phantom/patient-a"
b="$out/phantom/patient-b"
"$tidal" model info "$out/patient-a.vdb" | tee "$out/model-info.txt"
"$tidal" model eval --model "$out/patient-a.vdb" --truth "$a" --truth-labels "$a/labels-00.nii.gz" \
  | tee "$out/eval-a.txt"
"$tidal" model eval --model "$out/patient-b.vdb" --truth "$b" --truth-labels "$b/labels.nii.gz" --calibrate-surrogate \
  --picture "$out/patient-b-eval.png" | tee "$out/eval-b.txt"
echo "== patient B at mid-exhale (v = 300 ml, v' = -200 ml/s), warped by the transferred model"
"$tidal" warp --model "$out/patient-b.vdb" --volume 300 --flow -200 --out "$out/patient-b-300ml.nii.gz"

echo "== replay: the live run's breathing through a fresh model service (launch/stations/replay.toml)"
"$tidal" launch launch/stations/replay.toml out="$out" log="$live" --run-dir "$out/replay-run" --lines
replayed="$out/replay-run/replay.mcap"
# A field digest is (surrogate_seq, v, v', flags, hash of the displacements): a replayed field
# equals its live one when the whole record but the service's own count (header.seq) is equal.
digests() {
  "$tidal" log cat "$1" --topics /model/field/digest |
    sed -n 's/.*"surrogate_seq":\([0-9]*\),\(.*\)/\1 \2/p' | sort
}
digests "$live" >"$out/digests-live.txt"
digests "$replayed" >"$out/digests-replay.txt"
live_fields=$(wc -l <"$out/digests-live.txt")
same_fields=$(comm -12 "$out/digests-live.txt" "$out/digests-replay.txt" | wc -l)

echo "== bus latency benchmark (quick)"
build/bin/bus_latency --quick | tee "$out/bus_latency.txt"

"$tidal" log check "$live" >"$out/station-log-check.txt"
"$tidal" log info "$live" >"$out/station-log-info.txt"
"$tidal" doctor >"$out/doctor.txt"

# The newest message of a topic in the live log, and one number of it.
last_of() { "$tidal" log cat "$live" --topics "$1" | tail -n 1; }
number() {  # KEY JSON [DECIMALS]
  sed -n "s/.*\"$1\":\([-0-9.e+]*\).*/\1/p" <<<"$2" | head -n 1 | xargs printf "%.${3:-0}f"
}
haptics=$(last_of /haptics/stats)
frame=$(last_of /render/stats)
needle=$(last_of /haptics/needle)
status=$(last_of /station/status)

echo
echo "== summary"
echo "station:        $duration s live run after the tasks; ${station_seconds} s with the phantom and both models"
echo "processes (name, restarts, exit code) at the end of the run:"
sed 's/},{/}\n{/g' <<<"$status" | sed -n 's/.*"name":"\([^"]*\)".*"restarts":\([0-9]*\).*"exit_code":\(-\?[0-9]*\).*/  \1 restarts \2 exit \3/p'
echo "topics (messages, rate) in the log:"
grep -E '^ +/' "$out/station-log-info.txt" | sed 's/^ */  /'
echo "haptics:        period p99 $(number period_p99_us "$haptics") µs, compute p99 $(number compute_p99_us "$haptics") µs," \
  "$(number ticks "$haptics") ticks, realtime $(sed -n 's/.*"realtime":\([a-z]*\).*/\1/p' <<<"$haptics")"
echo "needle:         depth $(number depth_mm "$needle" 1) mm, $(number layers "$needle") layers punctured, tissue label $(number tissue_label "$needle"), axial force $(number axial_force_n "$needle" 2) N"
echo "render:         $(number fps "$frame" 1) fps (frames of $(number width "$frame")x$(number height "$frame"), side-by-side stereo), $(find "$frames" -name '*.png' | wc -l) frames in $frames"
echo "recorder:       $(grep -m1 -E 'tidal record: (missed|wrote)' "$out/station-run/record.log")"
echo "                $(cat "$out/station-log-check.txt")"
echo "build:          $(grep -m1 'leave-one-phase-out' "$out/station-run/model-a.log" || true)"
echo "transfer:       $(grep -m1 'inverse consistency' "$out/station-run/model-b.log" || true)"
echo "                $(grep -m1 'DICE' "$out/station-run/model-b.log" || true)"
echo "replay:         $same_fields of $live_fields live field digests reproduced bit for bit ($replayed)"
echo "patient B, transferred model against B's true motion at B's surrogate, calibrated to A's range (mm):"
sed -n '2p' "$out/eval-b.txt"
grep -E '^(body|lungs|liver|tumour) ' "$out/eval-b.txt"
echo "shared memory afterwards: $(cat "$out/doctor.txt")"
echo "pictures: $(cd "$out" && find . -maxdepth 1 -name '*.png' | sort | tr '\n' ' ')"
echo "          and the rendered frames in $frames/$([ -e "$frames/frames.mp4" ] && echo ", as a video in $frames/frames.mp4")"
echo "files:"
find "$out" -maxdepth 2 -type f -not -path "$out/phantom/*" | sort |
  while read -r f; do printf '  %s (%s bytes)\n' "$f" "$(stat -c %s "$f")"; done
echo "  $out/phantom/ ($(find "$out/phantom" -type f | wc -l) files, $(du -sh "$out/phantom" | cut -f1))"
[ "$same_fields" -eq "$live_fields" ] && [ "$live_fields" -gt 0 ] ||
  { echo "station: the replay did not reproduce the live run's fields" >&2; exit 1; }
