#!/usr/bin/env bash
# Runs every experiment of specs/experiments/ into docs/results/NAME/ (results.json and
# chart.svg/png), after fetching the meshes they render. Times each one.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-meshes.sh >/dev/null
cargo build --release -q
for name in ${@:-horizon prediction fig8 fig9 stability convergence convergence-real}; do
    start=$(date +%s)
    ./target/release/kairos experiment "specs/experiments/$name.toml" --out "docs/results/$name" 2>"docs/results/$name.log" >/dev/null \
        || { echo "$name failed; see docs/results/$name.log" >&2; exit 1; }
    echo "$name: $(( $(date +%s) - start )) s"
done
