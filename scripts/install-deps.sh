#!/usr/bin/env bash
# Installs every Debian package Tidal needs to build, test and benchmark, and the npm test
# tooling. The README's commands and .ci/run both call this; it is the one package list.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(
  build-essential cmake ninja-build pkg-config git
  ccache   # the headless build reuses the full build's objects (.ci/run sets CCACHE_BASEDIR)
  clang-format
  clang libclang-rt-14-dev   # libFuzzer targets (tests/fuzz/run.sh, .ci/run)
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev libcli11-dev libfmt-dev
  libglm-dev zlib1g-dev libpng-dev
  libfreetype-dev libfontconfig-dev fonts-dejavu-core   # text on pictures
  libnifti2-dev libgdcm-dev libopenvdb-dev   # NIfTI, DICOM, the patient package
  liblog4cplus-dev         # OpenVDB's log, sent to stderr so that stdout stays parseable
  libboost-iostreams-dev   # OpenVDB's headers and find module need Boost; Debian forgot the dependency
  iceoryx libiceoryx-posh-dev   # peer in bench/bus_latency
  plastimatch dcmtk             # interoperability peers in tests
  socat                          # Modbus RTU pty pairs in tests
  libmodbus-dev libhidapi-dev libv4l-dev   # spirometry backends
  libspnav-dev libx11-dev                  # tidal-haptics' spacenav backend (a SpaceMouse)
  libtomlplusplus-dev                      # service configuration files
  libzstd-dev liblz4-dev                   # MCAP log chunks (zstd, LZ4 frames)
  libisal-dev                              # MCAP CRC-32 at ~35 GB/s (zlib's: ~2.5 GB/s)
  libxxhash-dev                            # tidal record: the hash of a motion field (XXH3)
  libseccomp-dev                           # tests: the publish path makes no system call
  elastix                                  # peer in bench/registration
  libglfw3-dev libepoxy-dev libegl-dev libgl1-mesa-dri   # tidal-render: window, GL loader, EGL
  xvfb xauth xdotool                       # tests: tidal-render's window on a virtual display, keys sent to it
  ffmpeg                                   # tidal-render --offscreen: the frames as a video too
  cyclonedds-dev cyclonedds-tools          # tidal-bridge (DDS, ROS 2 naming); idlc and ddsperf in its tests and bench
  libssl-dev                               # tidal-bridge: SHA-256 of ROS 2 type hashes (OpenSSL)
  libopenigtlink-dev                       # the OpenIGTLink server for 3D Slicer
)

sudo_if_needed() { if [ "$(id -u)" -ne 0 ]; then sudo "$@"; else "$@"; fi; }

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# Node.js runs the CDR conformance test; any node >= 18 with npm will do.
command -v node >/dev/null 2>&1 || missing+=(nodejs npm)

if [ ${#missing[@]} -gt 0 ]; then
  echo "install-deps: installing ${missing[*]}"
  sudo_if_needed apt-get update
  sudo_if_needed env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}"
fi

# Test tooling from the npm registry, pinned by the lock file.
if [ ! -d tests/conformance/node_modules ] || [ tests/conformance/package-lock.json -nt tests/conformance/node_modules ]; then
  (cd tests/conformance && npm ci --no-audit --no-fund --loglevel=error)
fi
