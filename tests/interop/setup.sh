#!/usr/bin/env bash
# Set up the interop test's tools in folder $1: a Python virtual environment with the official
# `mcap` reader and `jsonschema`, and Foxglove's SceneUpdate JSON Schema from the official
# @foxglove/schemas npm package (written to $1/SceneUpdate.json).
set -euo pipefail
dir="$1"
mkdir -p "$dir"
[ -x "$dir/venv/bin/python" ] || python3.11 -m venv "$dir/venv"
"$dir/venv/bin/pip" install --quiet --disable-pip-version-check "mcap==1.6.0" "jsonschema==4.26.0"
npm install --silent --no-audit --no-fund --prefix "$dir" "@foxglove/schemas@2.1.0"
(cd "$dir" && node -e "process.stdout.write(JSON.stringify(require('@foxglove/schemas/jsonschema').SceneUpdate))" > SceneUpdate.json)
