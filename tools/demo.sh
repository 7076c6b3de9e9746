#!/usr/bin/env bash
# VesselNav's main job on its built-in default: set-up, then `vesselnav demo`, which writes its
# results under out/demo. Extra arguments go to `vesselnav demo` (see `vesselnav demo --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
tools/setup.sh
cargo run --release -p vesselnav-firmware-host -- demo --out out/demo "$@"
