#!/usr/bin/env bash
# Embree against kairos's CPU kernel, one thread, the same mesh and the same rays, in one run:
#   scripts/embree-bench.sh MESH [--coherent] [--rays N]
# Needs Debian's libembree-dev (installed here if missing). Builds kairos with its optional
# Embree kernel (`--features embree`) and reports both of kairos's kernels beside Embree's C API.
set -euo pipefail
cd "$(dirname "$0")/.."
mesh=${1:?usage: scripts/embree-bench.sh MESH [--coherent] [--rays N]}
shift
if [ ! -e /usr/include/embree3/rtcore.h ]; then
    apt-get install -y --no-install-recommends libembree-dev >/dev/null
fi
mkdir -p target/embree-bench
gcc -O3 -march=native -o target/embree-bench/embree-bench scripts/embree-bench.c -lembree3 -lm
cargo build --release -q --features embree
dump=target/embree-bench/rays.bin
ours=$(target/release/kairos bench trace "$mesh" "$@" --dump "$dump" --json)
fast=$(target/release/kairos --kernel embree bench trace "$mesh" "$@" --json)
theirs=$(target/embree-bench/embree-bench "$dump")
python3 - "$ours" "$fast" "$theirs" <<'PY'
import json, sys
k, f, e = (json.loads(a) for a in sys.argv[1:4])
print(f"{k['triangles']} triangles, {k['rays']} {'coherent' if k['coherent'] else 'incoherent'} rays, one thread")
print(f"{'':20}{'build s':>10}{'closest Mrays/s':>18}{'any Mrays/s':>14}{'hit %':>8}")
for name, r in (("kairos obvhs", k), ("kairos --kernel embree", f), (f"Embree {e['embree']} (C)", e)):
    print(f"{name:20}{r['build_s']:>10.3f}{r['closest_rays_per_s'] / 1e6:>18.2f}{r['any_rays_per_s'] / 1e6:>14.2f}{100 * r['hit_fraction']:>8.2f}")
for name, r in (("obvhs", k), ("--kernel embree", f)):
    print(f"kairos {name} / Embree: closest hit {r['closest_rays_per_s'] / e['closest_rays_per_s']:.2f}, any hit {r['any_rays_per_s'] / e['any_rays_per_s']:.2f}")
PY
