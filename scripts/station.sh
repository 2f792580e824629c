#!/usr/bin/env bash
# The main job. Installs what is missing, builds Release into build/, and runs the most
# complete pipeline that exists today:
#   1. the built-in phantom patients (SIZE³, 14 breathing phases of patient A, a breath-hold CT
#      of patient B, the true motion of both);
#   2. the reference motion model from patient A's 4D CT (tidal model build: every phase
#      registered to the reference, the model fitted, its leave-one-phase-out error);
#   3. its transfer to patient B (tidal model transfer: B registered to A, ψ⁻¹∘φ∘ψ refitted),
#      and both models scored against the true motion and labels (tidal model eval);
#   4. patient B warped to a breathing state by the transferred model;
#   5. the station's first processes on shared memory: patient B's spirometer, simulated by
#      tidal-device-emulator as a Modbus TCP device playing B's breathing trace, read by
#      tidal-spirometry into /breathing/surrogate at 50 Hz; tidal-model turning each sample into
#      a /model/field (64³) of patient B; both read back by the topic tools and recorded to
#      out/station.mcap (tidal record, fields as digests, checked by tidal log); tidal-haptics
#      with a scripted hand pushing the needle into B's liver at 1 kHz; then the bus
#      latency benchmark.
# Results go to out/; the summary at the end lists them.
#
#   bash scripts/station.sh [--size N]   phantom grid, default 96 (128 takes about 10 minutes
#                                        to build the model on 2 cores; 64 about 1)
set -euo pipefail
size=96
while [ $# -gt 0 ]; do
  case "$1" in
    --size) size="$2"; shift 2 ;;
    *) echo "usage: bash scripts/station.sh [--size N]" >&2; exit 2 ;;
  esac
done
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTIDAL_WERROR=ON >/dev/null
cmake --build build

out=out
rm -rf "$out"
mkdir -p "$out"
export TIDAL_DOMAIN="station-$$"
tidal=build/bin/tidal

started=$SECONDS
echo "== the phantom patients (${size}³, 14 phases)"
"$tidal" phantom --out "$out/phantom" --size "$size"
a="$out/phantom/patient-a"
b="$out/phantom/patient-b"
echo "== the reference model: patient A's 14 phases registered to phase 00, a1·v + a2·v' + a3 fitted"
"$tidal" model build --study "$a" --out "$out/patient-a.vdb" | tee "$out/model-build.txt"
build_seconds=$((SECONDS - started))
"$tidal" model info "$out/patient-a.vdb" | tee "$out/model-info.txt"
"$tidal" model info "$out/patient-a.vdb" --json >"$out/model-info.json"
echo "== transfer to patient B: B's CT registered to A's reference, ψ⁻¹∘φ∘ψ refitted"
"$tidal" model transfer --model "$out/patient-a.vdb" --target "$b/ct.nii.gz" \
  --target-labels "$b/labels.nii.gz" --out "$out/patient-b.vdb" | tee "$out/model-transfer.txt"
echo "== evaluation against the true motion and labels"
"$tidal" model eval --model "$out/patient-a.vdb" --truth "$a" --truth-labels "$a/labels-00.nii.gz" \
  | tee "$out/eval-a.txt"
"$tidal" model eval --model "$out/patient-b.vdb" --truth "$b" --truth-labels "$b/labels.nii.gz" --calibrate-surrogate \
  | tee "$out/eval-b.txt"
"$tidal" model eval --model "$out/patient-b.vdb" --truth "$b" --truth-labels "$b/labels.nii.gz" --calibrate-surrogate \
  --json --picture "$out/patient-b-eval.png" >"$out/eval-b.json"
model_seconds=$((SECONDS - started))
echo "== patient B at mid-exhale (v = 300 ml, v' = -200 ml/s), warped by the transferred model"
"$tidal" warp --model "$out/patient-b.vdb" --volume 300 --flow -200 --out "$out/patient-b-300ml.nii.gz"

echo "== the station: patient B's spirometer (a Modbus TCP device emulator playing B's trace)"
echo "   -> tidal-spirometry -> /breathing/surrogate -> tidal-model (patient B) -> /model/field (64³)"
# B's spirometer calibrated to the model's millilitres from one breathing cycle (the phases of
# B's surrogate.csv): B's range of v mapped linearly onto the training range, as
# `tidal model eval --calibrate-surrogate` does, so that B's breath-hold CT is the reference.
"$tidal" model info "$out/patient-b.vdb" --json >"$out/patient-b-info.json"
json_number() { sed -n "s/.*\"$1\":\([-0-9.e+]*\).*/\1/p" "$out/patient-b-info.json"; }
read -r own_min own_max < <(awk -F, 'NR > 1 { if (NR == 2 || $3 < lo) lo = $3; if (NR == 2 || $3 > hi) hi = $3 }
                                     END { print lo, hi }' "$b/surrogate.csv")
read -r register_scale register_offset < <(awk -v a="$own_min" -v b="$own_max" \
  -v c="$(json_number volume_min_ml)" -v d="$(json_number volume_max_ml)" \
  'BEGIN { s = (d - c) / (b - a); printf "%.9g %.9g\n", 0.1 * s, c - a * s }')
# The device: a volume in 0.1 ml steps of B's own spirometer, an int16 input register.
spirometer_config() {  # scale offset port
  cat <<EOF
[device]
backend = "modbus-tcp"
host = "127.0.0.1"
port = $3
poll_hz = 50
timeout_ms = 200

[device.registers.volume]
address = 0
function = 4
type = "int16"
scale = $1
offset = $2
EOF
}
spirometer_config 0.1 0 502 >"$out/spirometer-device.toml"
build/bin/tidal-device-emulator modbus --tcp 0 --trace "$b/spirometry.csv" --map "$out/spirometer-device.toml" \
  >"$out/emulator.log" 2>&1 &
emulator=$!
spirometry="" model="" haptics="" recorder=""
trap 'kill $emulator $spirometry $model $haptics $recorder 2>/dev/null || true; "$tidal" doctor --clean >/dev/null 2>&1 || true' EXIT
for _ in $(seq 100); do grep -q '^ready' "$out/emulator.log" && break; sleep 0.1; done
port=$(sed -n 's/^port=//p' "$out/emulator.log")
# The station's configuration: the same device, its register read in the model's ml.
{
  echo "# Patient B's spirometer, calibrated to the reference model (B's $own_min … $own_max ml"
  echo "# onto the training range): tidal-spirometry --config spirometer.toml"
  spirometer_config "$register_scale" "$register_offset" "$port"
} >"$out/spirometer.toml"
build/bin/tidal-model --patient "$out/patient-b.vdb" --grid 64 2>"$out/tidal-model.log" &
model=$!
build/bin/tidal-spirometry --config "$out/spirometer.toml" 2>"$out/tidal-spirometry.log" &
spirometry=$!
# The trainee: a scripted hand pushes the needle through patient B's skin into the liver and
# holds it there, feeling the breathing field (tidal-haptics, sim backend; docs/haptics.md).
cat >"$out/haptics.toml" <<EOF
patient = "patient-b.vdb"  # relative to this file
[device]
backend = "sim"
start_mm = [-60, -125, -60]
[[device.move]]
to_mm = [-60, -40, -60]
speed_mm_s = 30
pause_s = 60  # held in the liver while B breathes, for the rest of the run
[[device.move]]
to_mm = [-60, -125, -60]
speed_mm_s = 30
[needle]
direction = [0, 1, 0]
EOF
build/bin/tidal-haptics --config "$out/haptics.toml" 2>"$out/tidal-haptics.log" &
haptics=$!
# The whole run recorded: every topic, the fields as digests (docs/recording.md).
"$tidal" record --all -o "$out/station.mcap" --launch "$out/spirometer.toml" >"$out/record.txt" 2>&1 &
recorder=$!
"$tidal" topic echo /model/info -n 1 --json --wait 20 >"$out/model-topic-info.json"
"$tidal" topic hz /model/field --duration 2.5 --wait 20 --json >"$out/field-rate.jsonl"
"$tidal" topic echo /breathing/surrogate -n 3 --json --wait 5 >"$out/surrogate.jsonl"
"$tidal" topic list --json >"$out/topics.json"
"$tidal" topic info /breathing/surrogate >"$out/topic-info.txt"
"$tidal" topic hz /breathing/surrogate --duration 2.5 --json >"$out/surrogate-rate.jsonl"
"$tidal" topic echo /haptics/stats -n 1 --json --wait 5 >"$out/haptics-stats.json"
"$tidal" topic echo /haptics/needle -n 1 --json --wait 5 >"$out/needle.json"
kill -INT $recorder
wait $recorder
kill -INT $haptics
wait $haptics
kill -INT $spirometry
wait $spirometry
kill -INT $model
wait $model
kill -INT $emulator
wait $emulator || true

echo "== bus latency benchmark (quick)"
build/bin/bus_latency --quick | tee "$out/bus_latency.txt"

"$tidal" doctor >"$out/doctor.txt"
"$tidal" log check "$out/station.mcap" >"$out/station-log-check.txt"
"$tidal" log info "$out/station.mcap" >"$out/station-log-info.txt"

echo
echo "== summary"
echo "spirometer:     $(tail -n 1 "$out/tidal-spirometry.log")"
echo "model service:  $(tail -n 1 "$out/tidal-model.log")"
echo "surrogate samples read back: $(wc -l <"$out/surrogate.jsonl") (first: $(head -n 1 "$out/surrogate.jsonl" | cut -c 1-160))"
echo "surrogate rate: $(tail -n 1 "$out/surrogate-rate.jsonl")"
echo "field rate:     $(tail -n 1 "$out/field-rate.jsonl")"
echo "haptics:        $(tail -n 1 "$out/tidal-haptics.log")"
echo "                loop $(cut -c 1-200 "$out/haptics-stats.json" | sed 's/.*"period_p50_us"/"period_p50_us"/')"
echo "needle:         $(sed 's/.*"depth_mm"/"depth_mm"/' "$out/needle.json" | cut -c 1-220)"
echo "recording:      $(cat "$out/station-log-check.txt") (tidal log info: station-log-info.txt)"
echo "phantom grid:   ${size}³ (bash scripts/station.sh --size 128 for the full 128³ phantom)"
echo "time:           phantom and model build ${build_seconds} s; with transfer and evaluation ${model_seconds} s"
echo "build:          $(grep -m1 'leave-one-phase-out' "$out/model-build.txt" || true)"
echo "transfer:       $(grep -m1 'inverse consistency' "$out/model-transfer.txt" || true)"
echo "                $(grep -m1 'DICE' "$out/model-transfer.txt" || true)"
echo "patient B, transferred model against B's true motion at B's surrogate, calibrated to A's range (mm):"
sed -n '2p' "$out/eval-b.txt"
grep -E '^(body|lungs|liver|tumour) ' "$out/eval-b.txt"
echo "shared memory afterwards: $(cat "$out/doctor.txt")"
echo "pictures: $(cd "$out" && find . -name '*.png' | sort | tr '\n' ' ')"
echo "files:"
find "$out" -maxdepth 1 -type f | sort | while read -r f; do printf '  %s (%s bytes)\n' "$f" "$(stat -c %s "$f")"; done
echo "  $out/phantom/ ($(find "$out/phantom" -type f | wc -l) files, $(du -sh "$out/phantom" | cut -f1))"
