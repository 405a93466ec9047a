#!/usr/bin/env bash
# The verification run of a change on a card, within a time limit: the parity
# tests, the bench (and the same bench of a baseline binary, to compare), the
# parity tests again on the compute_61 PTX (the Pascal image), then the dense
# four-way channel at area fractions 5 % and 10 % for the time that is left.
#   here:   scripts/gpu.sh build   (copies this script into carry/)
#           optionally a baseline: carry/baseline/psc-lbm (psc-lbm of an
#           earlier commit, built the same way)
#   there:  [LIMIT=570] bash carry/gpu_verify.sh
# Everything it writes is packed into $OUT/verify.tgz (default ./gpu-logs), also
# when the limit cuts it short: nvidia-smi.txt, info.txt, parity.txt, bench.txt,
# bench_base.txt, parity_ptx61.txt, dense_*.log and the dense runs' CSVs
# (analyse with scripts/budget.py DIR 8000 --across).
set -uo pipefail
C="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
t0=$(date +%s)
limit=${LIMIT:-570}
el() { echo $(($(date +%s) - t0)); }
left() { echo $((limit - $(el))); }
out="${OUT:-$PWD/gpu-logs}"
mkdir -p "$out"
W="$(mktemp -d)"
pack() { (cd "$W" && tar czf "$out/verify.tgz" .) 2>/dev/null; echo "packed at $(el) s"; }
trap pack EXIT
nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm,clocks.max.mem --format=csv > "$W/nvidia-smi.txt" 2>&1
cat "$W/nvidia-smi.txt"
"$C/psc-lbm" info > "$W/info.txt" 2>&1
head -30 "$W/info.txt"
PSC_LBM_REQUIRE_GPU=1 timeout $(( $(left) < 200 ? $(left) - 5 : 200 )) "$C/cuda_parity" --test-threads=1 --nocapture > "$W/parity.txt" 2>&1
echo "parity: exit $? at $(el) s"
grep -E "^test |test result|panicked" "$W/parity.txt" | tail -40
[ "$(left)" -lt 60 ] && exit 0
timeout $(( $(left) < 160 ? $(left) - 5 : 160 )) "$C/psc-lbm" bench --backend cuda --steps 100 > "$W/bench.txt" 2>&1
echo "bench: exit $? at $(el) s"
grep -E "^device|copy|MLUPS|four-way" "$W/bench.txt" | head -60
if [ -x "$C/baseline/psc-lbm" ] && [ "$(left)" -gt 70 ]; then
  timeout 60 "$C/baseline/psc-lbm" bench --backend cuda --steps 100 > "$W/bench_base.txt" 2>&1
  echo "baseline bench: exit $? at $(el) s"
  grep -E "MLUPS|four-way" "$W/bench_base.txt" | head -30
fi
if [ "$(left)" -gt 200 ]; then
  PSC_LBM_FORCE_PTX61=1 PSC_LBM_REQUIRE_GPU=1 timeout 120 "$C/cuda_parity" --test-threads=1 > "$W/parity_ptx61.txt" 2>&1
  echo "parity on the compute_61 PTX: exit $? at $(el) s"
  grep -E "test result|panicked|FAILED" "$W/parity_ptx61.txt" | head
fi
for vf in 0.05 0.10; do
  l=$(left)
  [ "$l" -lt 60 ] && break
  "$C/psc-lbm" check "$C/cases/paper/fourway_800ppm.toml" --unset particles.count \
    --set particles.volume_fraction=$vf --set numerical.steps=168000 --set output.every=0 \
    --set output.budget_every=2000 --set output.probes_every=500 --print-case > "$W/dense_$vf.toml"
  timeout $((l - 25)) "$C/psc-lbm" run "$W/dense_$vf.toml" --backend cuda --out "$W/d$vf" > "$W/dense_$vf.log" 2>&1
  echo "dense $vf: exit $? at $(el) s"
  tail -5 "$W/dense_$vf.log"
  rm -f "$W/d$vf"/*.h5
done
