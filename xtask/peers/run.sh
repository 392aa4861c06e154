#!/usr/bin/env bash
# Measures the peer figure of docs/performance.md: Gymnasium's CartPole-v1 steps/s, in a
# virtual environment under target/ that this script creates (gymnasium and numpy from PyPI).
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=target/peers-venv
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet gymnasium numpy
fi
exec "$venv/bin/python" xtask/peers/gymnasium_cartpole.py
