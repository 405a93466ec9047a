#!/usr/bin/env bash
# The paper's 64-particle comparison at full size on the CPU engine (f64):
# fluid_ref, oneway_64 and fourway_64 of cases/paper/, then the report.
# Took 2547 + 124 + 2637 s on 2 cores (2026-12-14). Usage: run.sh [OUT]
set -uo pipefail
cd "$(dirname "$0")/../../.."
o="${1:-/tmp/cpu_paper}"
mkdir -p "$o/cases"
[ -x target/release/psc-lbm ] || cargo build --release
sed '/^\[particles\]/,/^\[output\]/{/^\[output\]/!d}' cases/paper/fourway_64.toml > "$o/cases/fluid_ref.toml"
cp cases/paper/oneway_64.toml cases/paper/fourway_64.toml "$o/cases/"
for n in fluid_ref oneway_64 fourway_64; do
  rm -rf "${o:?}/$n"; mkdir -p "$o/$n"
  s=$(date +%s)
  RUST_LOG=warn target/release/psc-lbm run "$o/cases/$n.toml" --backend cpu --out "$o/$n" > "$o/$n/run.log" 2>&1
  echo "$n exit $? in $(( $(date +%s) - s )) s" >> "$o/done.txt"
done
"$(scripts/py-venv)" scripts/paper_report.py "$o" "$o/doc"
