#!/usr/bin/env bash
# VesselNav's full test suite, as CI runs it (.ci/run): set-up, formatting, lints, the core's MCU
# builds, the host tests and the core on the emulated Cortex-M4F. Stops at the first failing step
# and prints the time of each step.
set -euo pipefail
cd "$(dirname "$0")/.."

STEPS=()
TIMES=()
now_ms() { echo $(($(date +%s%N) / 1000000)); }
secs() { printf '%d.%d s' $(($1 / 1000)) $(($1 % 1000 / 100)); }
T_START=$(now_ms)

step() {
    local name=$1
    shift
    printf '\n==> %s: %s\n' "$name" "$*"
    local t0
    t0=$(now_ms)
    if ! "$@"; then
        printf '\nFAILED: %s (after %s): %s\n' "$name" "$(secs $(($(now_ms) - t0)))" "$*"
        exit 1
    fi
    STEPS+=("$name")
    TIMES+=($(($(now_ms) - t0)))
    printf '<== %s: %s\n' "$name" "$(secs "${TIMES[-1]}")"
}

in_mcu() { (cd firmware-mcu && "$@"); }

step "setup" tools/setup.sh
step "fmt" cargo fmt --all --check
step "fmt (firmware-mcu)" in_mcu cargo fmt --check
step "clippy" cargo clippy --workspace --all-targets -- -D warnings
step "core for thumbv7em" cargo build -p vesselnav-core --target thumbv7em-none-eabihf
step "core for thumbv7em + defmt" cargo build -p vesselnav-core --target thumbv7em-none-eabihf --features defmt
step "test" cargo test --workspace
step "clippy (firmware-mcu)" in_mcu cargo clippy --release --all-targets -- -D warnings
step "mcu tests (QEMU)" in_mcu cargo test --release

printf '\nAll steps passed.\n'
for i in "${!STEPS[@]}"; do
    printf '  %-28s %10s\n' "${STEPS[$i]}" "$(secs "${TIMES[$i]}")"
done
printf '  %-28s %10s\n' "total" "$(secs $(($(now_ms) - T_START)))"
