#!/usr/bin/env bash
# Embree against kairos's CPU kernel, one thread, the same mesh and the same rays, in one run:
#   scripts/embree-bench.sh MESH [--coherent] [--rays N]
# Needs Debian's libembree-dev (installed here if missing) and a release build of kairos.
set -euo pipefail
cd "$(dirname "$0")/.."
mesh=${1:?usage: scripts/embree-bench.sh MESH [--coherent] [--rays N]}
shift
if [ ! -e /usr/include/embree3/rtcore.h ]; then
    apt-get install -y --no-install-recommends libembree-dev >/dev/null
fi
mkdir -p target/embree-bench
gcc -O3 -march=native -o target/embree-bench/embree-bench scripts/embree-bench.c -lembree3 -lm
cargo build --release -q
dump=target/embree-bench/rays.bin
ours=$(target/release/kairos bench trace "$mesh" "$@" --dump "$dump" --json)
theirs=$(target/embree-bench/embree-bench "$dump")
python3 - "$ours" "$theirs" <<'PY'
import json, sys
k, e = json.loads(sys.argv[1]), json.loads(sys.argv[2])
print(f"{k['triangles']} triangles, {k['rays']} {'coherent' if k['coherent'] else 'incoherent'} rays, one thread")
print(f"{'':14}{'build s':>10}{'closest Mrays/s':>18}{'any Mrays/s':>14}{'hit %':>8}")
for name, r in (("kairos", k), (f"Embree {e['embree']}", e)):
    print(f"{name:14}{r['build_s']:>10.3f}{r['closest_rays_per_s'] / 1e6:>18.2f}{r['any_rays_per_s'] / 1e6:>14.2f}{100 * r['hit_fraction']:>8.2f}")
print(f"kairos / Embree: closest hit {k['closest_rays_per_s'] / e['closest_rays_per_s']:.2f}, any hit {k['any_rays_per_s'] / e['any_rays_per_s']:.2f}")
PY
