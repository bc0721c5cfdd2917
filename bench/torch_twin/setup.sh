#!/usr/bin/env bash
# Makes bench/torch_twin/.venv with the pinned PyTorch the twin was measured with, for
# `reinbot-lab bench model --compare-torch` and run.sh. PyPI only (torch's default wheel, ~1 GB
# with its CUDA libraries; the twin runs on the CPU).
#
#   bash bench/torch_twin/setup.sh            # uses python3.12 (pyenv: PYENV_VERSION=3.12.1)
#   PYTHON=/usr/bin/python3.11 bash bench/torch_twin/setup.sh
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PYTHON="${PYTHON:-python3.12}"
if [[ -x "$here/.venv/bin/python" ]] && "$here/.venv/bin/python" -c 'import torch' 2>/dev/null; then
  echo "$here/.venv already has torch $("$here/.venv/bin/python" -c 'import torch; print(torch.__version__)')"
  exit 0
fi
"$PYTHON" -m venv "$here/.venv"
"$here/.venv/bin/pip" install --quiet torch==2.15.0 numpy==2.5.5
"$here/.venv/bin/python" -c 'import torch; print("torch", torch.__version__, "in", "'"$here/.venv"'")'
