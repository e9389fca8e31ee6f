#!/usr/bin/env bash
# The allocator comparison of docs/results/allocator.md: four workloads for a fixed number of
# steps (validation off), each under glibc's defaults, glibc as nerf-cli tunes it (the
# default), mimalloc and jemalloc (preloaded; Debian: apt-get install libmimalloc2.0
# libjemalloc2). Run from the repository root after `cargo build --release`; prints one line
# per run with the fit's own speed line and its peak memory. ROUNDS=2 repeats the whole table.
set -euo pipefail
BIN="${BIN:-${CARGO_TARGET_DIR:-target}/release/nerf-cli}"
LIB=/usr/lib/x86_64-linux-gnu
OUT="$(mktemp -d)"
declare -A WORK=(
  [image]="--config configs/image-pe.toml --set train.steps=300"
  [nerf]="--config configs/quickstart.toml --set train.steps=60"
  [ngp]="--config configs/lego-ngp.toml --set train.steps=60"
  [mpi]="--config configs/fern-mpi.toml --set train.steps=60"
)
for round in $(seq "${ROUNDS:-1}"); do
  for work in image nerf ngp mpi; do
    for alloc in glibc tuned mimalloc jemalloc; do
      case $alloc in
        glibc) env=(NERF_MALLOC=default) ;;
        tuned) env=() ;;
        mimalloc) env=(NERF_MALLOC=default LD_PRELOAD="$LIB/libmimalloc.so.2") ;;
        jemalloc) env=(NERF_MALLOC=default LD_PRELOAD="$LIB/libjemalloc.so.2") ;;
      esac
      rm -rf "$OUT/run"
      # shellcheck disable=SC2086
      line=$(env "${env[@]}" "$BIN" fit ${WORK[$work]} --set eval.every=0 --out "$OUT/run" --quiet 2>&1 | tail -1)
      rss=$(grep -o '"peak_rss_mib": [0-9.]*' "$OUT/run/summary.json" | grep -o '[0-9.]*$')
      echo "$round $work $alloc | $line | peak ${rss} MiB"
    done
  done
done
rm -rf "$OUT"
