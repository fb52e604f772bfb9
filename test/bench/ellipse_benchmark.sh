#!/usr/bin/env bash
# Ellipse benchmark: our arc-based detector vs OpenCV's findEllipses and EdgeDrawing, one run.
# Makes build/venv-bench (opencv-contrib-python-headless cannot live in .venv beside
# opencv-python-headless) on first use, then runs test/bench/ellipse_benchmark.py with the project
# on PYTHONPATH. Arguments go to the benchmark, e.g.:
#   bash test/bench/ellipse_benchmark.sh --crops 300 --json build/ellipse_bench.json
#   bash test/bench/ellipse_benchmark.sh --synthetic renderer --synth-root build/synth
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="$ROOT/build/venv-bench"
if [ ! -x "$VENV/bin/python" ] || ! cmp -s "$ROOT/requirements-bench.txt" "$VENV/.requirements"; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check -r "$ROOT/requirements-bench.txt"
    cp "$ROOT/requirements-bench.txt" "$VENV/.requirements"
fi
cd "$ROOT"
PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}" exec "$VENV/bin/python" test/bench/ellipse_benchmark.py "$@"
