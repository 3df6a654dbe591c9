#!/usr/bin/env bash
# The main job: install what is missing, build, and replay the bundled sample recording
# (data/sample, the aero_flight reference flight) through the pipeline, printing the accuracy table.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)" --target egoflow
mkdir -p out
./build/bin/egoflow replay data/sample --output out/sample_estimates.csv --plot out/sample.png
