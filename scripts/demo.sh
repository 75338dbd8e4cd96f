#!/usr/bin/env bash
# Set up virtr if needed, then run the built-in demo. Extra arguments go to `virtr demo`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
exec "${VIRTR_VENV:-$ROOT/.venv}/bin/virtr" demo "$@"
