#!/usr/bin/env bash
# Mutation testing of ONE module with the tests that cover it (mutmut 3.x).
#
#   bash scripts/mutation.sh MODULE [TESTS...]
#
#   MODULE  a source file, e.g. aeproc/detection/hits.py or models/grain/contact.py
#   TESTS   test files or node ids to run against each mutant; default: every test file
#           under tests/ that names the module's dotted path (e.g. `aeproc.detection.hits`)
#
# mutmut is installed on demand into .venv (it is not a project dependency). Nothing is
# written into the working tree: the project is copied to $AEPROC_MUTATION_DIR/<module>
# (default /tmp/aeproc-mutation), mutmut's configuration is a setup.cfg written in that
# copy, and its `mutants/` folder lives there too. The copy is kept for `mutmut show`
# / `mutmut browse` (cd there); delete it when done.
#
# Environment: MUTATION_JOBS (parallel mutants, default 2), MUTATION_TIMEOUT_MULTIPLIER
# (a mutant is a time-out when it runs longer than this many times the clean run of its
# tests, default 2), MUTATION_TIMEOUT_CONSTANT_S (seconds added to that, default 2).
#
# Prints the counts (killed / survived / timeout / no coverage / ...) and the diff of every
# surviving mutant.
set -euo pipefail
if [ $# -lt 1 ]; then
    sed -n '2,20p' "$0" >&2
    exit 2
fi
ROOT=$(cd "$(dirname "$0")/.." && pwd)
MODULE=${1#./}
shift
if [ ! -f "$ROOT/$MODULE" ] || [[ "$MODULE" != *.py ]]; then
    echo "mutation.sh: MODULE '$MODULE' is not a .py file under $ROOT" >&2
    exit 2
fi
PY="$ROOT/.venv/bin/python"
if ! "$PY" -c 'import mutmut, sys; sys.exit(int(mutmut.__version__.split(".")[0]) != 3)' 2>/dev/null; then
    "$PY" -m pip install --quiet --disable-pip-version-check 'mutmut>=3,<4'
fi
DOTTED=${MODULE%.py}
DOTTED=${DOTTED//\//.}
if [ $# -gt 0 ]; then
    TESTS=("$@")
else
    PKG=${DOTTED%.*}
    NAME=${DOTTED##*.}
    mapfile -t TESTS < <(cd "$ROOT" && grep -rlE --include='test_*.py' \
        "${DOTTED//./\\.}([^a-zA-Z0-9_]|\$)|from ${PKG//./\\.} import .*\\b${NAME}\\b" tests | sort)
    if [ ${#TESTS[@]} -eq 0 ]; then
        echo "mutation.sh: no test file names ${DOTTED}; give the tests after the module" >&2
        exit 2
    fi
fi
SLUG=${DOTTED//./_}
WORK=${AEPROC_MUTATION_DIR:-/tmp/aeproc-mutation}/$SLUG
case "$WORK" in
    "$ROOT"|"$ROOT"/*) echo "mutation.sh: AEPROC_MUTATION_DIR must be outside $ROOT" >&2; exit 2 ;;
esac
rm -rf "$WORK"
mkdir -p "$WORK"
# the sources, tests and the files tests read (pyproject for the pytest options, docs, sample)
tar -C "$ROOT" --exclude='__pycache__' --exclude='*.nbi' --exclude='*.nbc' \
    -cf - aeproc models tests benchmarks pyproject.toml docs sample_waveforms README.md | tar -C "$WORK" -xf -
{
    echo "[mutmut]"
    echo "source_paths ="
    echo "    aeproc/"
    echo "    models/"
    echo "only_mutate = $MODULE"
    echo "pytest_add_cli_args = -p no:cacheprovider -p no:xdist -q -x"
    echo "pytest_add_cli_args_test_selection ="
    for t in "${TESTS[@]}"; do echo "    $t"; done
    echo "timeout_multiplier = ${MUTATION_TIMEOUT_MULTIPLIER:-2}"
    echo "timeout_constant = ${MUTATION_TIMEOUT_CONSTANT_S:-2}"
    echo "use_git_change_detection = False"
    # tests that load a benchmark's reference code (test_tails: bench_dense) need it in mutants/
    echo "also_copy ="
    echo "    benchmarks/"
} > "$WORK/setup.cfg"
echo "== mutmut on $MODULE, tests: ${TESTS[*]}"
echo "== work copy: $WORK"
cd "$WORK"
# numba caches compiled kernels beside the source: keep them inside the copy
export NUMBA_CACHE_DIR="$WORK/.numba_cache"
# one BLAS thread per mutant: with OpenBLAS's default threads the response solvers' tests took
# ~11x the CPU (66 s wall against 4-6 s) on the 2 shared cores, and mutants ran into time-outs
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" \
    MKL_NUM_THREADS="${MKL_NUM_THREADS:-1}"
"$ROOT/.venv/bin/mutmut" run --max-children "${MUTATION_JOBS:-2}" > "$WORK/run.log" 2>&1 || {
    tail -40 "$WORK/run.log" >&2
    echo "mutation.sh: mutmut run failed (log: $WORK/run.log)" >&2
    exit 1
}
"$ROOT/.venv/bin/mutmut" export-cicd-stats > /dev/null
"$PY" - "$WORK/mutants/mutmut-cicd-stats.json" "$MODULE" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
keys = ["total", "killed", "survived", "timeout", "no_tests", "suspicious", "skipped",
        "segfault", "check_was_interrupted_by_user"]
print(f"== {sys.argv[2]}: " + ", ".join(f"{k} {s[k]}" for k in keys if k in s))
EOF
"$ROOT/.venv/bin/mutmut" results --all true 2>/dev/null | sed 's/^ *//' > "$WORK/results.txt"
# every mutant not killed: survived, timeout, no tests, suspicious (diffs below)
grep -E ': (survived|timeout|no tests|suspicious|segfault)$' "$WORK/results.txt" \
    | while IFS= read -r line; do
        m=${line%%: *}
        echo
        echo "---- $m (${line##*: })"
        "$ROOT/.venv/bin/mutmut" show "$m" | sed -n '/^@@/,$p'
    done
