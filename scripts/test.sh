#!/usr/bin/env bash
# Set up, then run the test suite: in parallel (pytest-xdist, one worker per core; all tests of a file
# run on one worker, so a module's expensive fixture runs once; the longest files first, see
# tests/conftest.py LONGEST_FIRST) with line coverage of diffbot_mj and
# analytic measured in the same run, subprocesses included (coverage's patch = ["subprocess"], see
# pyproject.toml). Ends with the coverage table; its last line is the TOTAL. Arguments go to pytest
# (e.g. scripts/test.sh tests/test_cli.py -x); the whole suite also fails below 90 % coverage.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit $?
export MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa
# one xdist worker per core already: OpenBLAS's own threads (one per core by default) on the models' 6x6
# and 8x8 matrices only compete with the other worker (measured under load: a paper-model fit 7.9 s with
# them, 0.67 s without; one matrix exponential 80 ms against 0.02 ms). A test that wants more sets it.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
# every process's coverage data goes here, never into a test's working directory
cov_dir="$PWD/build/coverage"
rm -rf "$cov_dir" && mkdir -p "$cov_dir"
export COVERAGE_FILE="$cov_dir/.coverage"
.venv/bin/python -m pytest -n "${DIFFBOT_TEST_WORKERS:-auto}" --dist loadfile --no-loadscope-reorder --cov --cov-report= "$@"
rc=$?
fail_under=()
[ $# -eq 0 ] && fail_under=(--fail-under=90)
.venv/bin/python -m coverage report --skip-covered --sort=cover "${fail_under[@]}" || { [ $rc -ne 0 ] || rc=$?; }
exit $rc
