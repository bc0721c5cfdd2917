#!/usr/bin/env bash
# Makes bench/reward_reference/.venv with the pinned scikit-image, OpenCV and pyarrow that
# `reinbot-lab bench reward --compare-python` was measured with. PyPI only.
#
#   bash bench/reward_reference/setup.sh        # uses python3 (3.11 or 3.12)
#   PYTHON=python3.12 bash bench/reward_reference/setup.sh
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PYTHON="${PYTHON:-python3}"
if [[ -x "$here/.venv/bin/python" ]] && "$here/.venv/bin/python" -c 'import skimage, cv2, pyarrow' 2>/dev/null; then
  echo "$here/.venv is ready"
  exit 0
fi
"$PYTHON" -m venv "$here/.venv"
"$here/.venv/bin/pip" install --quiet scikit-image==0.26.0 opencv-python-headless==5.1.0.95 \
  pyarrow==26.0.1 numpy==2.4.6 scipy==1.17.1
"$here/.venv/bin/python" -c 'import skimage, cv2; print("scikit-image", skimage.__version__, "opencv", cv2.__version__)'
