#!/usr/bin/env bash
# Set up virtr if needed, then lint and run the test suite. Extra arguments go to pytest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
VENV="${VIRTR_VENV:-$ROOT/.venv}"
cd "$ROOT"
"$VENV/bin/ruff" check --no-cache src tests benchmarks
"$VENV/bin/ruff" format --no-cache --check src tests benchmarks
exec "$VENV/bin/python" -m pytest "$@"
