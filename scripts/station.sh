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
#   5. the station's first processes on shared memory: a breathing surrogate at 50 Hz on
#      /breathing/surrogate, tidal-model turning each sample into a /model/field (64³) of
#      patient B, read back by the topic tools; then the bus latency benchmark.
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
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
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

echo "== the station: surrogate at 50 Hz -> tidal-model (patient B) -> /model/field (64³)"
build/bin/tidal-model --patient "$out/patient-b.vdb" --grid 64 2>"$out/tidal-model.log" &
model=$!
"$tidal" topic pub /breathing/surrogate SurrogateSample \
  '{"volume_ml": 250.0, "flow_ml_s": 120.0, "source": "sim"}' \
  --rate 50 -n 250 &
publisher=$!
trap 'kill $publisher $model 2>/dev/null || true; "$tidal" doctor --clean >/dev/null 2>&1 || true' EXIT
"$tidal" topic echo /model/info -n 1 --json --wait 20 >"$out/model-topic-info.json"
"$tidal" topic hz /model/field --duration 2.5 --wait 20 --json >"$out/field-rate.jsonl"

"$tidal" topic echo /breathing/surrogate -n 3 --json --wait 5 >"$out/surrogate.jsonl"
"$tidal" topic list --json >"$out/topics.json"
"$tidal" topic info /breathing/surrogate >"$out/topic-info.txt"
"$tidal" topic hz /breathing/surrogate --duration 2.5 --json >"$out/surrogate-rate.jsonl"
wait $publisher
kill -INT $model
wait $model

echo "== bus latency benchmark (quick)"
build/bin/bus_latency --quick | tee "$out/bus_latency.txt"

"$tidal" doctor >"$out/doctor.txt"

echo
echo "== summary"
echo "surrogate samples read back: $(wc -l <"$out/surrogate.jsonl") (first: $(head -n 1 "$out/surrogate.jsonl" | cut -c 1-160))"
echo "surrogate rate: $(tail -n 1 "$out/surrogate-rate.jsonl")"
echo "field rate:     $(tail -n 1 "$out/field-rate.jsonl")"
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
