#!/usr/bin/env bash
# Run the aeproc test suite on a fresh machine: make .venv if needed, install
# aeproc with its test extra into it, lint, then run pytest on both cores.
# Extra arguments go to pytest (e.g. `bash scripts/test.sh -k contact`).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -m venv .venv
fi
# pip's build back-end prints warnings even with --quiet: keep them in a log, show it on failure
if ! .venv/bin/python -m pip install --quiet --disable-pip-version-check -e '.[test]' \
        > .venv/pip-install.log 2>&1; then
    cat .venv/pip-install.log >&2
    exit 1
fi
.venv/bin/python -m ruff check .
exec .venv/bin/python -m pytest -n 2 "$@"
