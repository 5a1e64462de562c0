#!/usr/bin/env bash
# One entry point that sets itself up: makes .venv (Python 3.11+) with the pinned dependencies the
# first time, or again when pyproject.toml changes, then runs what you ask for.
#   ./run.sh train [train.py args]   train (on whatever device JAX finds)
#   ./run.sh eval  [eval.py args]    replay a policy in CPU MuJoCo
#   ./run.sh test  [pytest args]     the whole test suite
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "run.sh: Python 3.11 or newer is needed (found $("$PY" --version 2>&1)); set PYTHON=..." >&2
  exit 2
fi
stamp=.venv/.installed-$(sha1sum pyproject.toml | cut -c1-12)
if [ ! -f "$stamp" ]; then
  echo "run.sh: setting up .venv (first run, or pyproject.toml changed)..." >&2
  "$PY" -m venv .venv
  # pip's and setuptools' notes go to a log, shown only if the install fails
  if ! { .venv/bin/python -m pip install -q --upgrade pip \
         && .venv/bin/python -m pip install -q -e ".[test]"; } > .venv/install.log 2>&1; then
    cat .venv/install.log >&2
    echo "run.sh: installing the dependencies failed (log above, and in .venv/install.log)" >&2
    exit 1
  fi
  rm -f .venv/.installed-*; touch "$stamp"
fi
cmd=${1:-}
[ $# -gt 0 ] && shift
case "$cmd" in
  train) exec .venv/bin/python train.py "$@" ;;
  eval) exec .venv/bin/python eval.py "$@" ;;
  test) exec .venv/bin/python -m pytest "$@" ;;
  *) echo "usage: ./run.sh train|eval|test [args]" >&2; exit 2 ;;
esac
