#!/usr/bin/env bash
# Machine instructions of one pass over the collision bench's scene: deterministic, where timings
# on this shared machine swing by 2x between consecutive runs. callgrind counts the bench with
# --repeat 1 and --repeat 0 (the same imports and scene set-up); the difference is one pass
# (100 frames by default: tracker step and warnings). Arguments go to the bench, e.g.
#   bash test/bench/collision_instructions.sh --filter kalman --cyclists 1
# About 1.5 min per count (valgrind runs Python some 40 times slower).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
if ! command -v valgrind > /dev/null; then
    echo 'collision_instructions.sh: valgrind is needed (Debian: apt install valgrind)' >&2
    exit 2
fi
count() {
    local repeat=$1; shift
    # .venv/bin/python may be a link to a wrapper: follow children to the interpreter.
    valgrind --tool=callgrind --callgrind-out-file=/dev/null --trace-children=yes \
        "$ROOT/.venv/bin/python" "$ROOT/test/bench/collision_predictor_bench.py" \
        --repeat "$repeat" "$@" 2>&1 > /dev/null | awk '/Collected/ {n = $4} END {print n}'
}
before=$(count 0 "$@")
after=$(count 1 "$@")
if [ -z "$before" ] || [ -z "$after" ]; then
    echo 'collision_instructions.sh: callgrind reported no count' >&2
    exit 1
fi
echo "$(( (after - before) / 1000000 )) M instructions per pass (bench args: ${*:-the defaults})"
