#!/usr/bin/env bash
# One command from a fresh clone: create .venv, install mitsuba-shade with its
# test and plot extras, and render the demo scenes into out/demo.
# Needs only Python >= 3.9 with venv; no root (LLVM comes from a PyPI wheel).
set -euo pipefail
cd "$(dirname "$0")"

PYTHON=${PYTHON:-python3}
if ! command -v "$PYTHON" >/dev/null 2>&1; then
    echo "setup.sh: $PYTHON not found; install Python 3 (Debian/Ubuntu: apt-get install python3 python3-venv)" >&2
    exit 1
fi
if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 9))'; then
    echo "setup.sh: Python >= 3.9 is required, found $("$PYTHON" --version 2>&1)" >&2
    exit 1
fi

if [ ! -x .venv/bin/python ]; then
    if ! "$PYTHON" -m venv .venv 2>/dev/null; then
        rm -rf .venv
        # Debian/Ubuntu ship venv's pip bootstrap separately.
        if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
            echo "setup.sh: installing python3-venv (apt-get)" >&2
            apt-get update -qq && apt-get install -y -qq python3-venv >/dev/null
            "$PYTHON" -m venv .venv
        else
            echo "setup.sh: '$PYTHON -m venv' failed; as root run: apt-get install python3-venv" >&2
            echo "          (or without root: pip install --user virtualenv && $PYTHON -m virtualenv .venv)" >&2
            exit 1
        fi
    fi
fi

echo "setup.sh: installing mitsuba-shade and its dependencies into .venv" >&2
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[test,plot,bench,cluster,anim,view,flip,tone,denoise,docs]'

echo "setup.sh: rendering the demo scenes" >&2
.venv/bin/mitsuba-shade demo --scenes scenes --output out/demo --force
echo "setup.sh: done. Pictures are in $(pwd)/out/demo; run the tests with: .venv/bin/python -m pytest" >&2
echo "setup.sh: build the docs with: .venv/bin/python -m sphinx -W --keep-going -b html docs docs/_build/html (the site: $(pwd)/docs/_build/html/index.html)" >&2
