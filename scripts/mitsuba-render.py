#!/usr/bin/env python3
"""Renders a Mitsuba 3 XML scene to PFM files (linear RGB, standard PFM: little-endian,
rows bottom to top), one per seed, for kairos's reference test.

    mitsuba-render.py SCENE --out-prefix P --seeds 1 2 3 [-D name=value ...] [--variant V]

Writes P<seed>.pfm and prints the variant used: llvm_ad_rgb when a libLLVM is found
(DRJIT_LIBLLVM_PATH, or Debian's libllvm19), else scalar_rgb, which needs nothing.
"""
import argparse
import os
import sys


def pick_variant(mi, wanted):
    if wanted:
        mi.set_variant(wanted)
        return wanted
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        found = [c for c in ("/usr/lib/x86_64-linux-gnu/libLLVM-19.so", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1") if os.path.exists(c)]
        if not found:
            mi.set_variant("scalar_rgb")
            return "scalar_rgb"
        os.environ["DRJIT_LIBLLVM_PATH"] = found[0]
    try:
        mi.set_variant("llvm_ad_rgb")
        return "llvm_ad_rgb"
    except Exception:  # no usable LLVM: the scalar variant is slower but needs nothing
        mi.set_variant("scalar_rgb")
        return "scalar_rgb"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("--out-prefix", required=True)
    ap.add_argument("--seeds", type=int, nargs="+", required=True)
    ap.add_argument("-D", dest="defines", action="append", default=[])
    ap.add_argument("--variant")
    a = ap.parse_args()
    import mitsuba as mi

    variant = pick_variant(mi, a.variant)
    params = dict(d.split("=", 1) for d in a.defines)
    scene = mi.load_file(a.scene, **params)
    for s in a.seeds:
        mi.Bitmap(mi.render(scene, seed=s)).write(f"{a.out_prefix}{s}.pfm")
    print(variant)
    return 0


if __name__ == "__main__":
    sys.exit(main())
