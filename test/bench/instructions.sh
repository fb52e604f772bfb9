#!/usr/bin/env bash
# Machine instructions of one bench's measured work: deterministic, where timings on this shared
# machine swing by 2x between runs and days. callgrind counts the bench with --repeat 1 and
# --repeat 0 (the same imports and inputs made); the difference is the work:
#   collision: one pass over collision_predictor_bench.py's scene (100 frames by default:
#              tracker step and warnings),
#              e.g. instructions.sh collision --filter kalman --cyclists 1
#   ellipse:   the fits of ellipse_fit_bench.py's crops, e.g. instructions.sh ellipse --crops 60
# Further arguments go to the bench. PYTHONPATH=<tree> counts another checkout's code. About
# 1.5 min per count (valgrind runs Python some 40 times slower).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
case "${1:-}" in
    collision) BENCH="$ROOT/test/bench/collision_predictor_bench.py" ;;
    ellipse) BENCH="$ROOT/test/bench/ellipse_fit_bench.py" ;;
    *) echo 'usage: instructions.sh collision|ellipse [bench arguments]' >&2; exit 2 ;;
esac
shift
if ! command -v valgrind > /dev/null; then
    echo 'instructions.sh: valgrind is needed (Debian: apt install valgrind)' >&2
    exit 2
fi
count() {
    local repeat=$1; shift
    # One BLAS thread: OpenBLAS's idle threads spin, and those instructions are not the work's.
    # .venv/bin/python may be a link to a wrapper: follow children to the interpreter.
    OPENBLAS_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file=/dev/null \
        --trace-children=yes "$ROOT/.venv/bin/python" "$BENCH" --repeat "$repeat" "$@" \
        2>&1 > /dev/null | awk '/Collected/ {n = $4} END {print n}'
}
before=$(count 0 "$@")
after=$(count 1 "$@")
if [ -z "$before" ] || [ -z "$after" ]; then
    echo 'instructions.sh: callgrind reported no count' >&2
    exit 1
fi
echo "$(( (after - before) / 1000000 )) M instructions" \
    "(bench $(basename "$BENCH"), args: ${*:-the defaults})"
