#!/usr/bin/env bash
# The paper's 64-particle comparison at full size on the CPU engine (f64):
# fluid_ref, oneway_64 and fourway_64 of cases/paper/, then the report.
# Took 2547 + 124 + 2637 s on 2 cores (2026-12-14). Usage: run.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/../../.."
o="${1:-/tmp/cpu_paper}"
bash scripts/paper.sh --backend cpu --out "$o" --doc "$o/doc" --parts main64,report
