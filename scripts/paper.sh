#!/usr/bin/env bash
# The paper's study in one command: runs the one-, two- and four-way cases of
# cases/paper/ (64 particles = 314 ppm, and 163 particles = 800 ppm), a loading
# sweep and a resolution check, then writes figures, CSV and docs/paper/report.md
# (scripts/paper_report.py).
#
#   scripts/paper.sh [--bin PATH] [--backend cuda|cpu|auto] [--out DIR] [--doc DIR]
#                    [--parts main,ref64,sweep,res,printed,report] [--quick]   (main64 / main800: the
#                    reference, one-way and four-way of the 64-particle / 800 ppm case; printed: the
#                    four-way case with the PSC operator as the paper prints it)
#
# Full size needs the CUDA engine (about 16 s per four-way run on an H100);
# --quick runs a 0.2 mm x 0.8 mm section of the channel (same dx, Re and particle
# size, particle counts scaled to its area, 1/25) that finishes on a CPU in
# minutes, for checking the pipeline. Its runs and its report go under
# out/paper-quick/ (report in out/paper-quick/report/, stamped as a pipeline
# check), never into docs/paper, unless --out / --doc say otherwise.
# On a GPU machine without Rust: build here with `scripts/gpu.sh build`, copy the
# repository with its carry/ folder there, and run e.g.
#   scripts/paper.sh --bin carry/psc-lbm --backend cuda --parts main,sweep
# (or scripts/paper_gpu.sh). What the results say: docs/paper/findings.md.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="$here/target/release/psc-lbm"
backend=auto
out=""
doc=""
parts="main,sweep,res,report"
quick=0
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) bin="$2"; shift 2 ;;
    --backend) backend="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --doc) doc="$2"; shift 2 ;;
    --parts) parts="$2"; shift 2 ;;
    --quick) quick=1; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
if [ "$quick" = 1 ]; then
  out="${out:-$here/out/paper-quick}"; doc="${doc:-$out/report}"
else
  out="${out:-$here/out/paper}"; doc="${doc:-$here/docs/paper}"
fi
if [ "$quick" = 1 ] && [ "$(cd "$(dirname "$doc")" 2>/dev/null && pwd)/$(basename "$doc")" = "$here/docs/paper" ]; then
  echo "--quick writes a pipeline check, not the study's report: give another --doc than docs/paper" >&2
  exit 2
fi
[ -x "$bin" ] || (cd "$here" && cargo build --release)
mkdir -p "$out/cases"
has() { [[ ",$parts," == *",$1,"* ]]; }
export RUST_LOG="${RUST_LOG:-warn}"

# Writes a variant of a paper case: variant SRC DST [--set KEY=VALUE | --unset KEY]...
# (psc-lbm check --print-case: every key typed and validated as in a case file;
# --quick's section of the channel first, so a variant's own keys win)
variant() {
  local src="$1" dst="$2"; shift 2
  local args=()
  if [ "$quick" = 1 ]; then
    args+=(--set physical.width=0.2e-3 --set physical.length=0.8e-3 --set numerical.cells_across=200
           --set numerical.steps=3000 --set output.every=0
           --set "output.profiles_at=[0.1e-3, 0.2e-3, 0.4e-3, 0.6e-3]")
    if grep -q '^insert_after' "$src" && [[ " $* " != *" --unset particles "* ]]; then
      args+=(--set particles.insert_after=500)
    fi
    # the absorbing layer at the same share of the channel (a twentieth)
    if grep -q '^absorbing_layer' "$src"; then args+=(--set numerical.absorbing_layer=40); fi
  fi
  "$bin" check "$src" "${args[@]}" "$@" --print-case > "$dst"
}
# json CASE KEY [check options...]: one derived number of a case (psc-lbm check --json)
json() {
  local case="$1" key="$2"; shift 2
  "$bin" check "$case" "$@" --json | python3 -c "import json, sys; print(json.load(sys.stdin)['$key'])"
}

# PAPER_RESUME=1: a run that finished before with the same case file is kept, and
# one that was interrupted (Ctrl-C, or SIGTERM from `timeout`: psc-lbm then
# writes a checkpoint) goes on from its checkpoint (scripts/paper_gpu.sh: a run
# cut short goes on where it stopped, within the case).
finished() { # finished CASEFILE LOG: the log's last "ran" line reached the case's end
  local total
  total=$(json "$1" steps)
  [ -n "$total" ] && grep "^ran " "$2" 2>/dev/null | tail -1 | grep -q "(to step $total)"
}
run_case() { # run_case NAME CASEFILE
  local name="$1" case="$2" dir="$out/$1"
  if [ "${PAPER_RESUME:-0}" = 1 ] && cmp -s "$case" "$dir/case.toml"; then
    if finished "$case" "$dir/run.log"; then
      echo "== $name: finished earlier with this case, kept"
      return
    fi
    if [ -f "$dir/checkpoint.h5" ]; then
      echo "== $name: resuming from $dir/checkpoint.h5"
      "$bin" run "$case" --backend "$backend" --out "$dir" --restart "$dir/checkpoint.h5" 2>&1 | tee -a "$dir/run.log"
      return
    fi
  fi
  echo "== $name ($case)"
  rm -rf "${dir:?}"
  mkdir -p "$dir"
  cp "$case" "$dir/case.toml"
  "$bin" run "$case" --backend "$backend" --out "$dir" 2>&1 | tee "$dir/run.log"
}

scale() { # particle count scaled to the quick section's area (1/25)
  if [ "$quick" = 1 ]; then echo $(( ($1 + 24) / 25 )); else echo "$1"; fi
}

# fluid_case DST [overrides...]: the paper channel without particles, same steps:
# the reference at the same instant (acoustic oscillations of the inlet/outlet
# channel cancel in the difference)
fluid_case() { local dst="$1"; shift; variant "$here/cases/paper/fourway_64.toml" "$dst" --unset particles "$@"; }

# main: both loadings, three models; main64 / main800: one loading, one- and four-way
tags=""; models="oneway fourway"
has main64 && tags="64"
has main800 && tags="$tags 800ppm"
has main && { tags="64 800ppm"; models="oneway twoway fourway"; }
if [ -n "$tags" ]; then
  fluid_case "$out/cases/fluid_ref.toml"
  run_case fluid_ref "$out/cases/fluid_ref.toml"
  for tag in $tags; do
    for m in $models; do
      n=64; [ "$tag" = 800ppm ] && n=163
      variant "$here/cases/paper/${m}_${tag}.toml" "$out/cases/${m}_${tag}.toml" --set particles.count="$(scale $n)"
      run_case "${m}_${tag}" "$out/cases/${m}_${tag}.toml"
    done
  done
fi

if has printed; then
  # the PSC operator as the paper prints it (no (1 - B) on the fluid collision;
  # particles.psc_operator, docs/DESIGN.md), on the 64-particle four-way case:
  # the run stops where it goes unstable, and the report says where
  variant "$here/cases/paper/fourway_64.toml" "$out/cases/printed_64.toml" --set particles.count="$(scale 64)" \
    --set particles.psc_operator=paper-printed --set numerical.check_every=10 --set output.every=0
  run_case printed_64 "$out/cases/printed_64.toml" || true
fi

if has ref64; then
  # the fluid-only reference in f64 on the same engine: separates the f32
  # round-off of the GPU runs from any difference of the engines
  fluid_case "$out/cases/fluid_ref64.toml" --set numerical.precision=f64
  run_case fluid_ref64 "$out/cases/fluid_ref64.toml"
fi

if has sweep; then
  # 1 particle = 4.9 ppm on this lattice: below that the one-way model is exact by
  # construction (no particle); the sweep spans 4.9 ppm to about 3000 ppm.
  # Two flow-throughs after insertion, so the ringing the insertion kicks up
  # (strong at high mass loading) has decayed over the second, which the report
  # averages; its own fluid-only reference of the same steps; last frame only.
  long=(--set numerical.steps=163732 --set output.every=0)
  [ "$quick" = 1 ] && long=(--set numerical.steps=5500 --set output.every=0)
  # One `psc-lbm sweep` (src/sweep.rs): the base is the four-way case with the
  # sweep's steps; the one-way runs differ from it in the coupling alone
  # (cases/paper/oneway_64.toml and fourway_64.toml differ in nothing else).
  variant "$here/cases/paper/fourway_64.toml" "$out/cases/sweep_base.toml" "${long[@]}"
  {
    echo 'base = "sweep_base.toml"'
    printf 'out = "%s"\n' "$out"
    printf '[[runs]]\nname = "sweep_fluid"\nunset = ["particles"]\n'
    done_counts=" "
    for n in ${PAPER_SWEEP_COUNTS:-1 5 20 163 600}; do  # e.g. PAPER_SWEEP_COUNTS="163 600"
      # --quick scales 1, 5 and 20 all to 1 particle: each particle count runs once,
      # named by the count it runs
      n="$(scale "$n")"
      [[ "$done_counts" == *" $n "* ]] && continue
      done_counts="$done_counts$n "
      for m in oneway fourway; do
        c=four-way; [ $m = oneway ] && c=one-way
        printf '[[runs]]\nname = "sweep_%s_%s"\nset = { "particles.coupling" = "%s", "particles.count" = %s }\n' "$m" "$n" "$c" "$n"
      done
    done
  } > "$out/cases/sweep.toml"
  # a sweep resumes what it finds; without PAPER_RESUME every run starts afresh
  [ "${PAPER_RESUME:-0}" = 1 ] || rm -rf "${out:?}"/sweep_fluid "${out:?}"/sweep_oneway_* "${out:?}"/sweep_fourway_*
  "$bin" sweep "$out/cases/sweep.toml" --backend "$backend"
fi

if has res; then
  # Particles of 5, 10 and 20 cells (dx = 1, 0.5, 0.25 um), same physics (Re,
  # Mach, particle size and density, spring in SI-consistent lattice units: k is
  # unchanged under the acoustic scaling dx/dt = const): the same development
  # time (4000 steps at 5 cells), then PAPER_RES_TIME seconds with particles
  # (default one flow-through, 2.9 ms, as the main runs; 0.25 ms was the short
  # window of earlier runs); each resolution has its own one-way run and
  # fluid-only reference.
  cells="5 10 20"; base=1000; t="${PAPER_RES_TIME:-2.9e-3}"
  if [ "$quick" = 1 ]; then cells="5 10"; base=200; t=0.05e-3; fi
  cells="${PAPER_RES_CELLS:-$cells}"  # e.g. PAPER_RES_CELLS=20: one resolution only
  for c in $cells; do
    across=$((base * c / 5))
    dev=$((4000 * c / 5))
    [ "$quick" = 1 ] && dev=$((500 * c / 5))
    # the time step at this resolution, from the case itself
    variant "$here/cases/paper/fourway_64.toml" "$out/cases/res_$c.dt.toml" --set numerical.cells_across="$across"
    dt=$(json "$out/cases/res_$c.dt.toml" dt)
    rm -f "$out/cases/res_$c.dt.toml"
    steps=$(python3 -c "print($dev + round($t / $dt))")
    for m in oneway fourway fluid; do
      src=$m; [ $m = fluid ] && src=fourway
      layer=$((200 * c / 5)); [ "$quick" = 1 ] && layer=$((40 * c / 5))
      res=(--set numerical.cells_across="$across" --set numerical.steps="$steps" --set output.every=0
           --set output.probes_every=$((500 * c / 5)) --set numerical.absorbing_layer="$layer")
      if [ $m = fluid ]; then
        fluid_case "$out/cases/res_${c}_$m.toml" "${res[@]}"
      else
        variant "$here/cases/paper/${src}_64.toml" "$out/cases/res_${c}_$m.toml" "${res[@]}" \
          --set particles.insert_after="$dev"
      fi
      run_case "res_${c}_$m" "$out/cases/res_${c}_$m.toml"
    done
  done
fi

if has report; then
  py=python3
  python3 -c "import h5py, matplotlib" 2>/dev/null || py="$("$here/scripts/py-venv")"
  xs="0.5e-3,1.0e-3,1.5e-3,2.0e-3,2.5e-3,3.0e-3,3.5e-3"
  [ "$quick" = 1 ] && xs="0.1e-3,0.2e-3,0.4e-3,0.6e-3"
  PAPER_QUICK="$quick" PAPER_XS="$xs" "$py" "$here/scripts/paper_report.py" "$out" "$doc"
fi
