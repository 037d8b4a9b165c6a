#!/usr/bin/env bash
# The benchmark on a CUDA machine (under 5 minutes): the same table as on the CPU, on --arch cuda,
# then the CPU in the same run for the ratio. Writes gpu_bench.json and cpu_bench.json into ${OUT:-.}.
set -euo pipefail
cd "$(dirname "$0")/.."
export TI_SKIP_VERSION_CHECK=ON
python -m pip install -q . >/dev/null
out="${OUT:-.}"
timeout 200 ca-river bench --arch cuda --sizes 256,1024,4096,8192 --json "$out/gpu_bench.json"
timeout 80 ca-river bench --arch cpu --sizes 256,1024 --parallel-sizes "" --json "$out/cpu_bench.json"
