#!/usr/bin/env bash
# Installs what VesselNav's builds, tests and tools need. Idempotent: each step checks first and
# skips what is already there, so running it again costs about a second.
#   - the Rust target thumbv7em-none-eabihf (the core's MCU build) and rustfmt/clippy;
#   - qemu-system-arm (the emulated Cortex-M4F of firmware-mcu/), via apt-get (needs root);
#   - a Python virtual environment at ./venv with tools/requirements.txt (reinstalled only when
#     that file changes).
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf 'setup: %s\n' "$*"; }

if ! command -v rustup >/dev/null; then
    say "rustup not found: install Rust from https://rustup.rs first"
    exit 1
fi
if rustup target list --installed | grep -qx thumbv7em-none-eabihf; then
    say "rust target thumbv7em-none-eabihf: present"
else
    say "rust target thumbv7em-none-eabihf: adding"
    rustup target add thumbv7em-none-eabihf
fi
for component in rustfmt clippy; do
    if ! rustup component list --installed | grep -q "^$component"; then
        say "rust component $component: adding"
        rustup component add "$component"
    fi
done

apt_install() {
    if [ "$(id -u)" -ne 0 ]; then
        say "need root to apt-get install $*; install it and rerun"
        exit 1
    fi
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@"
}

if command -v qemu-system-arm >/dev/null; then
    say "qemu-system-arm: present ($(qemu-system-arm --version | head -n1))"
else
    say "qemu-system-arm: installing"
    apt_install qemu-system-arm
fi

PY=${PYTHON:-python3}
if [ ! -x venv/bin/python ]; then
    say "python venv: creating ./venv"
    if ! "$PY" -m venv venv; then
        rm -rf venv
        apt_install python3-venv
        "$PY" -m venv venv
    fi
fi
stamp=venv/.requirements.sha256
want=$(sha256sum tools/requirements.txt | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    say "python requirements: up to date"
else
    say "python requirements: installing tools/requirements.txt"
    venv/bin/python -m pip install --quiet --disable-pip-version-check -r tools/requirements.txt
    echo "$want" >"$stamp"
fi
say "done"
