#!/usr/bin/env bash
# The demo station's device configurations, written into the run folder on every launch (a task
# of demo.toml): patient B's spirometer calibrated to the transferred model's millilitres from
# one breathing cycle (B's surrogate.csv: B's range of v mapped linearly onto the training range,
# as `tidal model eval --calibrate-surrogate` does), and the scripted trainee's hand.
#
#   demo-configs.sh OUT RUN_DIR PORT     OUT holds phantom/ and patient-b.vdb (the tasks made them)
#
# Writes RUN_DIR/spirometer-device.toml (the emulator's register map: B's own ml in 0.1 ml steps),
# spirometer-modbus.toml (tidal-spirometry reading the emulator on 127.0.0.1:PORT),
# spirometer-file.toml + spirometer-trace.csv (the same calibrated trace, no device) and
# haptics.toml (the needle pushed into B's liver and held there).
set -euo pipefail
[ $# -eq 3 ] || { echo "usage: demo-configs.sh OUT RUN_DIR PORT" >&2; exit 2; }
out=$1 run=$2 port=$3
tidal=${TIDAL:-tidal}
b="$out/phantom/patient-b"
mkdir -p "$run"
info=$("$tidal" model info "$out/patient-b.vdb" --json)
json_number() { sed -n "s/.*\"$1\":\([-0-9.e+]*\).*/\1/p" <<<"$info"; }
read -r own_min own_max < <(awk -F, 'NR > 1 { if (NR == 2 || $3 < lo) lo = $3; if (NR == 2 || $3 > hi) hi = $3 }
                                     END { print lo, hi }' "$b/surrogate.csv")
read -r scale offset < <(awk -v a="$own_min" -v b="$own_max" \
  -v c="$(json_number volume_min_ml)" -v d="$(json_number volume_max_ml)" \
  'BEGIN { s = (d - c) / (b - a); printf "%.9g %.9g\n", s, c - a * s }')

modbus() {  # scale offset port
  cat <<TOML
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
TOML
}
modbus 0.1 0 "$port" >"$run/spirometer-device.toml"
{
  echo "# Patient B's spirometer, calibrated to the model (B's $own_min … $own_max ml onto the training range)"
  modbus "$(awk -v s="$scale" 'BEGIN { printf "%.9g", 0.1 * s }')" "$offset" "$port"
} >"$run/spirometer-modbus.toml"
awk -F, -v s="$scale" -v o="$offset" 'NR == 1 { print; next }
  { printf "%s,%.4f,%.4f\n", $1, $2 * s + o, $3 * s }' "$b/spirometry.csv" >"$run/spirometer-trace.csv"
cat >"$run/spirometer-file.toml" <<TOML
# Patient B's breathing trace, calibrated as spirometer-modbus.toml is, without a device
[device]
backend = "file"
path = "spirometer-trace.csv"
loop = true
TOML
cat >"$run/haptics.toml" <<TOML
patient = "$(realpath "$out/patient-b.vdb")"
spin_us = 300  # this VM's timer wake-ups come up to 0.4 ms late: spin the last 0.3 ms (docs/haptics.md)
[device]
backend = "sim"
start_mm = [-60, -125, -60]
[[device.move]]
to_mm = [-60, -40, -60]
speed_mm_s = 30
pause_s = 3600  # held in the liver while B breathes, for the rest of the run
[[device.move]]
to_mm = [-60, -125, -60]
speed_mm_s = 30
[needle]
direction = [0, 1, 0]
TOML
echo "demo-configs: spirometer scale $scale offset $offset (B's $own_min … $own_max ml), port $port"
