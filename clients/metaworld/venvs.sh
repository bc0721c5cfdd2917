# Sourced by run.sh and mixed.sh: the bridge's two Pythons, made on first use. Meta-World's side
# from the pinned requirements.txt; lerobot 0.6.1's writer, which needs Python >= 3.12.
VENV=${VENV:-target/metaworld-venv}
LEROBOT_VENV=${LEROBOT_VENV:-target/lerobot-venv}
PYTHON312=${PYTHON312:-python3.12}
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet -r clients/metaworld/requirements.txt
fi
if [ ! -x "$LEROBOT_VENV/bin/python" ]; then
  "$PYTHON312" -m venv "$LEROBOT_VENV"
  "$LEROBOT_VENV/bin/pip" install --quiet "lerobot[dataset]==0.6.1"
fi
PY="$VENV/bin/python"
