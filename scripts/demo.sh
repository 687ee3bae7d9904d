#!/usr/bin/env bash
# The main job on a fresh machine: make .venv if needed, install aeproc into it, then process the
# shipped synthetic sample (sample_waveforms/) into demo-output/report.html.
# Extra arguments go to `aeproc demo` (e.g. `bash scripts/demo.sh -o elsewhere`).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -m venv .venv
fi
# pip's build back-end prints warnings even with --quiet: keep them in a log, show it on failure
if ! .venv/bin/python -m pip install --quiet --disable-pip-version-check -e . \
        > .venv/pip-install.log 2>&1; then
    cat .venv/pip-install.log >&2
    exit 1
fi
if [ "$#" -eq 0 ]; then
    set -- -o demo-output
fi
exec .venv/bin/aeproc demo "$@"
