#!/usr/bin/env bash
# The paper's 800 ppm comparison (163 particles) at full size on the CPU engine
# (f64): fluid_ref, oneway_800ppm and fourway_800ppm of cases/paper/, then the
# report. Took 2 cores 2238 + 120 + 2640 s (2026-12-14). Usage: run.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/../../.."
o="${1:-/tmp/cpu_paper_800}"
bash scripts/paper.sh --backend cpu --out "$o" --doc "$o/doc" --parts main800,report
