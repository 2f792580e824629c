#!/usr/bin/env bash
# The main job. Installs what is missing, builds Release into build/, and runs the most
# complete pipeline that exists today:
#   1. the built-in phantom patient (128³, 14 breathing phases, known true motion);
#   2. registration of the deepest exhale to the reference phase (tidal register);
#   3. the regression motion model, fitted on the phantom's true phase fields (the sliding
#      registration that should estimate all 14 is not finished), and the patient warped to
#      a breathing state by it;
#   4. the station's first processes on shared memory: a breathing surrogate at 50 Hz on
#      /breathing/surrogate, tidal-model turning each sample into a /model/field (64³), read
#      back by the topic tools; then the bus latency benchmark.
# Results go to out/; the summary at the end lists them.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build

out=out
rm -rf "$out"
mkdir -p "$out"
export TIDAL_DOMAIN="station-$$"
tidal=build/bin/tidal

echo "== the phantom patient (128³, 14 phases)"
"$tidal" phantom --out "$out/phantom" --size 128
a="$out/phantom/patient-a"
echo "== registration: deepest exhale (phase 08) to the reference (phase 00)"
"$tidal" register --fixed "$a/phase-08.nii.gz" --moving "$a/phase-00.nii.gz" --out "$out/registered-08.nii.gz"
echo "== the regression motion model a1·v + a2·v' + a3, fitted on the true phase fields"
"$tidal" model fit --fields "$a"/true-field-*.nii.gz --surrogate "$a/surrogate.csv" \
  --reference "$a/phase-00.nii.gz" --labels "$a/labels-00.nii.gz" --out "$out/patient-a.vdb" \
  --residual | tee "$out/model-fit.txt"
"$tidal" model info "$out/patient-a.vdb" | tee "$out/model-info.txt"
"$tidal" model info "$out/patient-a.vdb" --json >"$out/model-info.json"
echo "== patient A at mid-exhale (v = 300 ml, v' = -200 ml/s), warped by the model"
"$tidal" warp --model "$out/patient-a.vdb" --volume 300 --flow -200 --out "$out/patient-a-300ml.nii.gz"

echo "== the station: surrogate at 50 Hz -> tidal-model -> /model/field (64³)"
build/bin/tidal-model --patient "$out/patient-a.vdb" --grid 64 2>"$out/tidal-model.log" &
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
echo "registration:   $(head -c 300 "$out/registered-08.json")"
echo "shared memory afterwards: $(cat "$out/doctor.txt")"
echo "model: $(grep -m1 'mean residual' "$out/model-fit.txt" || true)"
echo "pictures: $(cd "$out" && find . -name '*.png' | sort | tr '\n' ' ')"
echo "files:"
find "$out" -maxdepth 1 -type f | sort | while read -r f; do printf '  %s (%s bytes)\n' "$f" "$(stat -c %s "$f")"; done
echo "  $out/phantom/ ($(find "$out/phantom" -type f | wc -l) files, $(du -sh "$out/phantom" | cut -f1))"
