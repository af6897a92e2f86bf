#!/usr/bin/env bash
# Builds and runs the baro-sweep example of every language (Rust, C, C++, Fortran, Python), runs the
# Python test suite, and exits non-zero unless every language's CSV agrees with the Rust library to
# 1e-12 relative (nicil-capi/examples/compare.rs recomputes each row from that row's own rho, T, B).
#
#   examples/run.sh            (from anywhere; uses $CARGO_TARGET_DIR or ./target)
#
# Installs gfortran / g++ (apt-get) if missing, and maturin, numpy and pytest in a virtual environment
# under the target directory. Outputs go to $TARGET/examples-run/.
set -euo pipefail
start=$(date +%s)
ROOT=$(cd "$(dirname "$0")/.." && pwd)
cd "$ROOT"
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
export CARGO_TARGET_DIR=$TARGET
OUT=$TARGET/examples-run
LIB=$TARGET/release
mkdir -p "$OUT"
step() { printf '\n== %s (%ds)\n' "$*" $(($(date +%s) - start)); }

# --- tools -----------------------------------------------------------------------------------------
need=()
command -v cc >/dev/null || need+=(gcc)
command -v c++ >/dev/null || need+=(g++)
command -v gfortran >/dev/null || need+=(gfortran)
if ((${#need[@]})); then
    step "installing ${need[*]}"
    SUDO=; [ "$(id -u)" = 0 ] || SUDO=sudo
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
PY=${PYTHON:-python3}
VENV=$OUT/venv
if [ ! -x "$VENV/bin/python" ]; then
    step "python virtual environment"
    if ! "$PY" -m venv "$VENV"; then
        SUDO=; [ "$(id -u)" = 0 ] || SUDO=sudo
        $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq python3-venv >/dev/null
        "$PY" -m venv "$VENV"
    fi
fi
if ! "$VENV/bin/python" -c 'import maturin, numpy, pytest' 2>/dev/null; then
    "$VENV/bin/pip" install -q --disable-pip-version-check maturin numpy pytest
fi

# --- Rust: the library, its C ABI and the cargo examples -----------------------------------------------
step "cargo build -p nicil-capi (static + shared library, examples baro and compare)"
cargo build --release -q -p nicil-capi --lib --examples
step "Rust example"
"$LIB/examples/baro" "$OUT/rust.csv"

# --- C: static library -------------------------------------------------------------------------------
step "C example"
cc -std=c99 -O2 -Wall -Wextra -Werror -I nicil-capi/include examples/c/baro.c -o "$OUT/baro_c" \
    "$LIB/libnicil_capi.a" -lpthread -ldl -lm
"$OUT/baro_c" "$OUT/c.csv"

# --- C++: shared library -----------------------------------------------------------------------------
step "C++ example"
c++ -std=c++17 -O2 -Wall -Wextra -Werror -I nicil-capi/include examples/cpp/baro.cpp -o "$OUT/baro_cpp" \
    -L "$LIB" -lnicil_capi -Wl,-rpath,"$LIB"
"$OUT/baro_cpp" "$OUT/cpp.csv"

# --- Fortran: module + static library -----------------------------------------------------------------
step "Fortran example"
mkdir -p "$OUT/fortran"
gfortran -std=f2008 -O2 -Wall -Werror -J "$OUT/fortran" nicil-capi/fortran/nicil_mod.f90 examples/fortran/baro.f90 \
    -o "$OUT/baro_f" "$LIB/libnicil_capi.a" -lpthread -ldl -lm
"$OUT/baro_f" "$OUT/fortran.csv"

# --- Python: maturin wheel, example, pytest ------------------------------------------------------------
step "Python module (maturin build)"
rm -rf "$OUT/wheels"
(cd nicil-py && CARGO_TARGET_DIR=$TARGET/nicil-py "$VENV/bin/maturin" build --release -q -o "$OUT/wheels" -i "$VENV/bin/python")
"$VENV/bin/pip" install -q --disable-pip-version-check --force-reinstall --no-deps "$OUT"/wheels/nicil-*.whl
step "Python example"
"$VENV/bin/python" examples/python/baro.py "$OUT/python.csv"
"$VENV/bin/python" examples/python/warm.py 2000
step "pytest nicil-py/tests"
NICIL_RUST_BARO_CSV=$OUT/rust.csv NICIL_CAPI_LIB=$LIB/libnicil_capi.so \
    "$VENV/bin/python" -m pytest -q -p no:cacheprovider nicil-py/tests

# --- agreement ---------------------------------------------------------------------------------------
step "compare every language with the Rust library (1e-12 relative)"
"$LIB/examples/compare" --tol 1e-12 rust="$OUT/rust.csv" c="$OUT/c.csv" cpp="$OUT/cpp.csv" \
    fortran="$OUT/fortran.csv" python="$OUT/python.csv"
# The check must be able to fail: one eta changed by 1e-10 relative is caught.
awk -F, 'NR == 100 { $4 = sprintf("%.17e", $4 * (1 + 1e-10)) } { print }' OFS=, "$OUT/c.csv" > "$OUT/perturbed.csv"
if "$LIB/examples/compare" --tol 1e-12 perturbed="$OUT/perturbed.csv" >/dev/null; then
    echo "compare did not catch a 1e-10 perturbation" >&2
    exit 1
fi
step "all languages agree; examples/run.sh done in $(($(date +%s) - start)) s"
