#!/usr/bin/env bash
# The Python package's tests, the second half of the README's test command:
# installs the package the way a user does (`pip install ./python`), built
# against the workspace's own target folder in the dev profile, whose
# dependencies `cargo test --workspace` has already compiled (a release build
# would compile uvo and wgpu once more), then runs pytest against the `uvo`
# binary of the same build. Needs maturin, numpy and pytest
# (`python3 -m pip install maturin numpy pytest`); torch is optional.
set -euo pipefail
cd "$(dirname "$0")/.."
for module in maturin numpy pytest; do
  if ! python3 -c "import $module" 2>/dev/null; then
    echo "python/test.sh: python3 lacks $module: python3 -m pip install maturin numpy pytest" >&2
    exit 1
  fi
done
target="${CARGO_TARGET_DIR:-$PWD/target}"
cargo build --bin uvo
# --no-build-isolation: the maturin installed here, not a fresh download per run.
install=(python3 -m pip install -q --no-build-isolation --force-reinstall --no-deps ./python)
export MATURIN_PEP517_ARGS="--profile dev"
"${install[@]}" 2>/dev/null || "${install[@]}" --break-system-packages
if ! python3 -c "import torch" 2>/dev/null; then
  echo "python/test.sh: torch is not installed: uvo.loss is checked against finite differences of the float64 implementation, not against PyTorch autograd"
fi
# From the tests' folder, so that `import uvo` is the installed package.
cd python/tests
UVO_BIN="$target/debug/uvo" python3 -m pytest -q -rs .
