#!/usr/bin/env bash
# Runs every experiment of specs/experiments/ into docs/results/NAME/ (results.json and
# chart.svg/png), after fetching the meshes they render and building the dragon museum's
# block store (data/museum, 5.4 GiB, about 70 s) for out-of-core. Times each one.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-meshes.sh >/dev/null
cargo build --release -q
names=${@:-horizon prediction fig8 fig9 stability convergence convergence-real out-of-core}
if [[ " $names " == *" out-of-core "* && ! -f data/museum/manifest.json ]]; then
    ./target/release/kairos scene build --recipe specs/scenes/dragon-museum.toml --out data/museum >/dev/null
fi
for name in $names; do
    start=$(date +%s)
    ./target/release/kairos experiment "specs/experiments/$name.toml" --out "docs/results/$name" 2>"docs/results/$name.log" >/dev/null \
        || { echo "$name failed; see docs/results/$name.log" >&2; exit 1; }
    echo "$name: $(( $(date +%s) - start )) s"
done
