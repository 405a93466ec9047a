#!/usr/bin/env bash
# Builds the CUDA-enabled binaries here and runs them on a GPU machine.
#
#   scripts/gpu.sh build    (here, no GPU needed) builds psc-lbm and the CUDA test
#                           binary with the pinned nvcc (scripts/nvcc-venv, unless
#                           CUDA_HOME is set) and the compute_61 PTX (scripts/nvrtc12), strips their debug info and puts them,
#                           with this script, into carry/ (git-ignored). Prints the
#                           command to run on the GPU machine.
#   scripts/gpu.sh run      (on the GPU machine) runs `psc-lbm info`, the parity tests
#                           (tests/cuda_parity.rs, PSC_LBM_REQUIRE_GPU=1, one thread)
#                           two cases through `psc-lbm run --backend cuda` and
#                           `psc-lbm bench --backend cuda`, logging to $OUT (or
#                           ./gpu-logs) and printing a short summary last.
#
# Build here with `scripts/gpu.sh build`, copy the carry/ folder to any machine
# with an NVIDIA driver, and run `bash carry/gpu.sh run` there; or, for the
# parity tests, the bench and the paper study in one go within a time limit,
# `DEVICE_LIMIT=580 bash carry/gpu_session.sh` (scripts/gpu_session.sh). The GPU
# machine needs the driver but no Rust toolchain: everything it runs is built
# here. Extra arguments of `run` are passed to the bench (e.g. `--steps 50`).
# Environment: PSC_LBM_CUDA_ARCHS (e.g. sm_90) restricts the GPU targets of the
# build; PSC_LBM_SKIP_TESTS=1 / PSC_LBM_SKIP_CLI=1 / PSC_LBM_SKIP_BENCH=1 skip a part of `run`.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cmd="${1:-}"
shift || true

case "$cmd" in
build)
  cd "$here"
  if [ -z "${CUDA_HOME:-}" ]; then
    CUDA_HOME="$(scripts/nvcc-venv)"
    export CUDA_HOME
  fi
  # the compute_61 PTX for Pascal cards too (CUDA 12.0's NVRTC)
  if [ -z "${PSC_LBM_NVRTC12:-}" ]; then
    PSC_LBM_NVRTC12="$(scripts/nvrtc12)"
    export PSC_LBM_NVRTC12
  fi
  echo "nvcc: $CUDA_HOME/bin/nvcc" >&2
  cargo build --release --bin psc-lbm >&2
  tests="$(cargo test --release --test cuda_parity --no-run --message-format=json 2>/dev/null |
    python3 -c 'import json,sys
for l in sys.stdin:
    try: m=json.loads(l)
    except Exception: continue
    if m.get("reason")=="compiler-artifact" and m.get("executable") and m["target"]["kind"]==["test"]:
        print(m["executable"])')"
  [ -n "$tests" ] || { echo "no test binary found" >&2; exit 1; }
  mkdir -p carry
  objcopy --strip-debug target/release/psc-lbm carry/psc-lbm
  for t in $tests; do
    name="$(basename "$t")"
    objcopy --strip-debug "$t" "carry/${name%-*}"
  done
  cp scripts/gpu.sh scripts/gpu_session.sh scripts/gpu_verify.sh carry/
  # the case files, so that carry/ alone runs anywhere (`carry/psc-lbm run carry/cases/...`)
  rm -rf carry/cases && cp -r cases carry/cases
  chmod +x carry/*
  du -sh carry/* >&2
  echo "copy carry/ to a machine with an NVIDIA driver and run there: bash carry/gpu.sh run"
  ;;
run)
  bin="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
  [ -x "$bin/psc-lbm" ] || bin="$here/carry"
  out="${OUT:-$PWD/gpu-logs}"
  mkdir -p "$out"
  nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm,clocks.max.mem --format=csv 2>&1 | tee "$out/nvidia-smi.txt" || true
  "$bin/psc-lbm" info 2>&1 | tee "$out/info.txt"
  status=0
  if [ "${PSC_LBM_SKIP_TESTS:-0}" != 1 ]; then
    set +e
    PSC_LBM_REQUIRE_GPU=1 "$bin/cuda_parity" --test-threads=1 --nocapture >"$out/parity.txt" 2>&1
    status=$?
    set -e
    grep -E "^test |test result|relative|max |determinism|restart|poiseuille|worst|panicked|error" "$out/parity.txt" | tail -n 80 || true
  fi
  cases_dir="$here/cases"
  [ -d "$bin/cases" ] && cases_dir="$bin/cases"  # carry/ copied on its own
  if [ "${PSC_LBM_SKIP_CLI:-0}" != 1 ] && [ -d "$cases_dir" ]; then
    # end to end through the CLI: a fluid case and the paper's four-way case
    # (4000 fluid steps, then 500 with the 64 particles), output under /tmp
    for c in "cases/poiseuille.toml:" "cases/paper/fourway_64.toml:--steps 4500"; do
      f="${c%%:*}"; a="${c#*:}"
      [ -f "$cases_dir/${f#cases/}" ] || continue
      # shellcheck disable=SC2086
      "$bin/psc-lbm" run "$cases_dir/${f#cases/}" --backend cuda --out "/tmp/psc-run-$(basename "$f" .toml)" $a \
        >"$out/run-$(basename "$f" .toml).txt" 2>&1 || status=1
      grep -E "engine:|ran |error|unstable" "$out/run-$(basename "$f" .toml).txt" || true
    done
  fi
  if [ "${PSC_LBM_SKIP_BENCH:-0}" != 1 ]; then
    "$bin/psc-lbm" bench --backend cuda "$@" 2>&1 | tee "$out/bench.txt" || status=1
  fi
  exit $status
  ;;
*)
  sed -n '2,20p' "$0"
  exit 2
  ;;
esac
