#!/usr/bin/env bash
# The package as a user installs it: build the wheel, install it (with the train extra) into
# a fresh virtual environment that cannot see the checkout, and run .ci/smoke_installed.py
# from another directory.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
python -m build --wheel --outdir "$WORK/dist" "$ROOT" > "$WORK/build.log" 2>&1 || {
    cat "$WORK/build.log"; exit 1; }
WHEEL="$(ls "$WORK"/dist/*.whl)"
echo "wheel: $(basename "$WHEEL") ($(du -k "$WHEEL" | cut -f1) KiB)"
python -m venv "$WORK/venv"
"$WORK/venv/bin/pip" install -q torch==2.13.0
"$WORK/venv/bin/pip" install -q "$WHEEL[train]"
cp "$ROOT/.ci/smoke_installed.py" "$WORK/"
cd "$WORK"
env -u PYTHONPATH -u VIRTUAL_ENV PATH="$WORK/venv/bin:$PATH" "$WORK/venv/bin/python" smoke_installed.py
