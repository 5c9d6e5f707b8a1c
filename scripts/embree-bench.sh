#!/usr/bin/env bash
# Embree against kairos's CPU kernel, one thread, the same mesh and the same rays, in one run:
#   [REPEAT=3] scripts/embree-bench.sh MESH [--coherent] [--rays N]
# Needs Debian's libembree-dev (installed here if missing). Builds kairos with its optional
# Embree kernel (`--features embree`) and reports both of kairos's kernels beside Embree's C API.
# kairos traces each thread's rays as its jobs trace a queue, 4096 at a time
# (`Block::closest_many`).
# The three run in turn REPEAT times (the machine is noisy): each round's ratios against the
# faster of Embree's two APIs (a ray a call, streams of 4096) are printed, and their medians.
set -euo pipefail
cd "$(dirname "$0")/.."
mesh=${1:?usage: [REPEAT=3] scripts/embree-bench.sh MESH [--coherent] [--rays N]}
repeat=${REPEAT:-3}
shift
if [ ! -e /usr/include/embree3/rtcore.h ]; then
    apt-get install -y --no-install-recommends libembree-dev >/dev/null
fi
mkdir -p target/embree-bench
gcc -O3 -march=native -o target/embree-bench/embree-bench scripts/embree-bench.c -lembree3 -lm
cargo build --release -q --features embree
dump=target/embree-bench/rays.bin
runs=()
for ((i = 0; i < repeat; i++)); do
    dump_arg=()
    [ "$i" = 0 ] && dump_arg=(--dump "$dump")
    runs+=("$(target/release/kairos bench trace "$mesh" "$@" "${dump_arg[@]}" --json)")
    runs+=("$(target/release/kairos --kernel embree bench trace "$mesh" "$@" --json)")
    runs+=("$(target/embree-bench/embree-bench "$dump")")
done
python3 - "${runs[@]}" <<'PY'
import json, statistics, sys
runs = [json.loads(a) for a in sys.argv[1:]]
rounds = [runs[i:i + 3] for i in range(0, len(runs), 3)]
k = rounds[0][0]
print(f"{k['triangles']} triangles, {k['rays']} {'coherent' if k['coherent'] else 'incoherent'} rays, one thread, {len(rounds)} rounds")
print(f"{'':24}{'build s':>10}{'closest Mrays/s':>18}{'any Mrays/s':>14}{'hit %':>8}")
for n, (k, f, e) in enumerate(rounds):
    for name, r in (("kairos obvhs", k), ("kairos --kernel embree", f), (f"Embree {e['embree']} (C)", e)):
        print(f"{n + 1}: {name:21}{r['build_s']:>10.3f}{r['closest_rays_per_s'] / 1e6:>18.2f}{r['any_rays_per_s'] / 1e6:>14.2f}{100 * r['hit_fraction']:>8.2f}")
for n, (k, f, e) in enumerate(rounds):
    print(f"{n + 1}: {'Embree, streams (1M)':21}{'':>10}{e['closest_stream_rays_per_s'] / 1e6:>18.2f}{e['any_stream_rays_per_s'] / 1e6:>14.2f}")
# Against Embree's faster API in each round: one ray a call, or streams of 4096.
best = lambda e, kind: max(e[f"{kind}_rays_per_s"], e[f"{kind}_stream_rays_per_s"])
for j, name in ((0, "obvhs"), (1, "--kernel embree")):
    c = [r[j]["closest_rays_per_s"] / best(r[2], "closest") for r in rounds]
    a = [r[j]["any_rays_per_s"] / best(r[2], "any") for r in rounds]
    fmt = lambda xs: ", ".join(f"{x:.2f}" for x in xs)
    print(f"kairos {name} / Embree: closest hit {fmt(c)} (median {statistics.median(c):.2f}), any hit {fmt(a)} (median {statistics.median(a):.2f})")
PY
