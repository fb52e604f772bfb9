#!/usr/bin/env bash
# Machine instructions of the wheel ellipse fitter over the crops of ellipse_fit_bench.py:
# deterministic, where timings on this shared machine swing by 2x between days. callgrind counts
# the bench with --repeat 1 and --repeat 0 (the same crops made and converted); the difference
# is the fits. Arguments go to the bench, e.g.
#   bash test/bench/ellipse_instructions.sh --crops 100
#   bash test/bench/ellipse_instructions.sh --crops 100 --synth-root build/synth
# About 2 min per 100 crops (valgrind runs Python some 40 times slower).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
if ! command -v valgrind > /dev/null; then
    echo 'ellipse_instructions.sh: valgrind is needed (Debian: apt install valgrind)' >&2
    exit 2
fi
count() {
    local repeat=$1; shift
    # One BLAS thread: OpenBLAS's idle threads spin, and those instructions are not the fit's.
    # .venv/bin/python may be a link to a wrapper: follow children to the interpreter.
    OPENBLAS_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file=/dev/null \
        --trace-children=yes "$ROOT/.venv/bin/python" "$ROOT/test/bench/ellipse_fit_bench.py" \
        --repeat "$repeat" "$@" 2>&1 > /dev/null | awk '/Collected/ {n = $4} END {print n}'
}
before=$(count 0 "$@")
after=$(count 1 "$@")
if [ -z "$before" ] || [ -z "$after" ]; then
    echo 'ellipse_instructions.sh: callgrind reported no count' >&2
    exit 1
fi
echo "$(( (after - before) / 1000000 )) M instructions for the fits (bench args: ${*:-the defaults})"
