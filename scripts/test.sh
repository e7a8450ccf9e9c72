#!/usr/bin/env bash
# Runs every test of concrete-mps on a fresh machine:
#   1. a Python virtual environment with the pinned test tools (tests/requirements.txt),
#   2. the FMU package (target/fmu/ConcreteMPS.fmu) and the release binaries,
#   3. cargo test (all crates), then pytest (tests/python).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/requirements.txt

echo "== building release binaries and the FMU"
cargo build --release --workspace --bins
if [ -d fmu/src/bin ] && grep -q package-fmu fmu/Cargo.toml 2>/dev/null; then
  cargo run --release -p concrete-mps-fmu --bin package-fmu
fi

echo "== cargo test"
cargo test --release --workspace

echo "== pytest"
export CONCRETE_MPS_ROOT="$ROOT"
set +e
.venv/bin/python -m pytest -q tests/python
rc=$?
set -e
# pytest exits 5 when it collected no test: that is a failure of this script too.
exit $rc
