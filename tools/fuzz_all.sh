#!/usr/bin/env bash
# Runs the fuzz targets one after the other, one job each, SECS seconds each (default 390), from
# their seeds; the logs go to LOG_DIR (default /tmp). TARGETS picks some.
cd "$(dirname "$0")/../fuzz"
secs=${SECS:-390}
for t in ${TARGETS:-reconstructor png_input dicom_input recording calibration protocol_decoder}; do
  mkdir -p corpus/$t
  seeds=""; [ -d seeds/$t ] && seeds=seeds/$t
  echo "=== $t start $(date -u +%T)"
  nice -n 5 cargo +nightly fuzz run $t corpus/$t $seeds -- -max_total_time=$secs -timeout=60 -rss_limit_mb=2048 -print_final_stats=1 > "${LOG_DIR:-/tmp}/fuzz_$t.log" 2>&1
  echo "=== $t rc=$? end $(date -u +%T)"
  grep -E "stat::number_of_executed_units|stat::average_exec_per_sec|stat::peak_rss_mb|Done |SUMMARY|panicked|deadly|crash-|timeout-|oom-" "${LOG_DIR:-/tmp}/fuzz_$t.log" | head -12
done
