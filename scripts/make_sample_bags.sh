#!/usr/bin/env bash
# Regenerate bags/ from the project's own renderer: synth (procedural backgrounds only, so the bags
# carry no third-party images) -> tdcb2bag. Deterministic: same seeds, same messages (the CDR
# serialiser leaves its alignment padding bytes unset, so the files may differ byte for byte).
set -euo pipefail
cd "$(dirname "$0")/.."
CLI=.venv/bin/cyclist-state
SRC=build/sample_bag_sources
WIDTH=512 HEIGHT=256 FRAMES=30 FPS=10
# name scenario seed
SAMPLES=(
  "crossing_collision crossing_collision 1"
  "crossing_clear crossing_clear 2"
  "same_direction same_direction 3"
)
rm -rf "$SRC"
for sample in "${SAMPLES[@]}"; do
  read -r name scenario seed <<<"$sample"
  $CLI synth --scenario "$scenario" --frames $FRAMES --fps $FPS --seed "$seed" --out "$SRC" \
    --split test --width $WIDTH --height $HEIGHT
  $CLI tdcb2bag --root "$SRC" --split test --sequence "synth-$scenario-s$seed" \
    --out "bags/$name" --fps $FPS --overwrite
done
du -sh bags/*/
