#!/usr/bin/env bash
# Sets up a project-local venv (.venv) with the pinned packages and this package installed editable.
# Idempotent: a second run only checks that nothing changed (well under a second).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=.venv
stamp="$venv/.setup-stamp"
want="$(cat requirements.txt setup.py setup.cfg | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$venv/bin/experiment" ]; then
    exit 0
fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet -r requirements.txt
"$venv/bin/python" -m pip install --quiet --no-deps --editable .
echo "$want" > "$stamp"
echo "set-up done: $venv" >&2
