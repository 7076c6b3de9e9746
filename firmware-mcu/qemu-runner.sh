#!/bin/sh
# Runs a firmware image on QEMU's mps2-an386 (Cortex-M4F) with semihosting and a deterministic
# instruction-driven clock. Used as cargo's runner (see .cargo/config.toml); the exit status is
# the image's semihosting exit status.
set -e
exec qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -monitor none \
    -icount shift=7,align=off,sleep=off \
    -semihosting-config enable=on,target=native -kernel "$@"
