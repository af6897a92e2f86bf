#!/usr/bin/env bash
# Reads a dump written by spmhd's Phantom writer with sarracen (the field's Python reader) and compares
# `nimhd render` with sarracen's own interpolation of the same dump (tests/sarracen/check.py).
# Installs sarracen 1.4.1 and scikit-learn (sarracen imports it without declaring it) into
# ${CARGO_TARGET_DIR:-target}/sarracen-venv. Exits non-zero on any failed check.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
target="${CARGO_TARGET_DIR:-$root/target}"
case "$target" in /*) ;; *) target="$root/$target" ;; esac
venv="$target/sarracen-venv"
py="${PYTHON:-python3}"
if ! "$venv/bin/python" -c 'import sarracen, sklearn; assert sarracen.__version__ == "1.4.1"' 2>/dev/null; then
    rm -rf "$venv"
    "$py" -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check sarracen==1.4.1 scikit-learn
fi
cargo build --release --quiet -p spmhd --example phantom_sphere --example collapse_dump
cargo build --release --quiet --bin nimhd
work="$target/sarracen-check"
rm -rf "$work"
mkdir -p "$work"
"$target/release/examples/phantom_sphere" "$work" 24
"$target/release/examples/collapse_dump" "$work/collapse"
# numba (sarracen's backend) caches compiled kernels beside the package; keep them in the venv.
export NUMBA_CACHE_DIR="$venv/numba-cache"
exec "$venv/bin/python" "$root/tests/sarracen/check.py" --dir "$work" --nimhd "$target/release/nimhd"
