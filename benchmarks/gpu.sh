#!/usr/bin/env bash
# On a machine with a CUDA GPU (this project never needs one): the device tests on CUDA, then the
# throughput benchmarks on the CPU and on CUDA, one JSON object each, under runs/gpu/.
#
#   bash benchmarks/gpu.sh            # after `pip install -e ".[dev]"` with a CUDA build of torch
#
# The device tests are those that take the `device` fixture (the pinned training histories: a CUDA run
# must give the CPU's pins) and the ones that compare CUDA with the CPU directly (tests/world/test_env.py,
# tests/policy/test_guard.py: `test_cuda_matches_cpu`; tests/learn/test_prior_train.py: the prior trained on
# CUDA and on the CPU).
set -euo pipefail
cd "$(dirname "$0")/.."
python - <<'PY'
import sys, torch
if not torch.cuda.is_available():
    sys.exit(f"benchmarks/gpu.sh: no CUDA device (torch {torch.__version__}, built for CUDA {torch.version.cuda})")
print("CUDA:", torch.cuda.get_device_name(0), "| torch", torch.__version__)
PY
out=runs/gpu
mkdir -p "$out"
export OMP_WAIT_POLICY=PASSIVE
python -m pytest -n 0 --device cuda tests/learn/test_pinned.py tests/world/test_env.py tests/policy/test_guard.py \
    tests/learn/test_prior_train.py -k "pinned or cuda" | tee "$out/tests.txt"
for dev in cpu cuda; do
    python benchmarks/train_throughput.py --device "$dev" > "$out/train_throughput_$dev.json"
    python benchmarks/policy_throughput.py --device "$dev" > "$out/policy_throughput_$dev.json"
    python benchmarks/prior_throughput.py --device "$dev" > "$out/prior_throughput_$dev.json"
done
python benchmarks/naive_throughput.py > "$out/naive_throughput_cpu.json"  # the fused planner is a CPU kernel
echo "results in $out/"
