#!/usr/bin/env bash
# Drivers for the GPU backends on a machine without a GPU: Mesa's lavapipe (Vulkan on the
# CPU) for wgpu, PoCL (OpenCL on the CPU) for OpenCL. Debian/Ubuntu, as root; elsewhere it
# says what to install and leaves the machine as it is.
set -euo pipefail
PKGS="mesa-vulkan-drivers libvulkan1 pocl-opencl-icd ocl-icd-libopencl1"
if ! command -v apt-get >/dev/null || [ "$(id -u)" != 0 ]; then
    echo "install-gpu-drivers: not root on Debian/Ubuntu; install: $PKGS" >&2
    exit 0
fi
missing=""
for p in $PKGS; do
    dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
apt-get install -y --no-install-recommends $missing >/dev/null 2>&1 \
    || { apt-get update >/dev/null 2>&1 && apt-get install -y --no-install-recommends $missing >/dev/null 2>&1; }
