#!/usr/bin/env bash
# The device check, on a machine with an NVIDIA GPU (bench/gpu/prepare.sh built its inputs):
# the device tests on the GPU's Vulkan adapter, then `bench model` of small and paper on the
# CPU and the GPU beside the PyTorch twin on CUDA, in one table. About 10 minutes on one H100.
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! ldconfig -p | grep -q libvulkan; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
nvidia=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
[ -f "$nvidia" ] && export VK_DRIVER_FILES=$nvidia \
  __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
out=${OUT:-/tmp/gpu-check}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
.gpu-bin/reinbot devices | tee "$out/devices.txt"
REINBOT_TEST_DEVICE=${DEVICE:-vulkan} .gpu-bin/device-tests --test-threads 1 2>&1 \
  | tee "$out/device-tests.txt"
.gpu-bin/reinbot-lab bench model --presets "${PRESETS:-small,paper}" \
  --device "cpu,${DEVICE:-vulkan}" --compare-torch --torch-device cuda --python python3 \
  --train-steps 5 --infer-steps 10 2>&1 | tee "$out/bench.txt"
