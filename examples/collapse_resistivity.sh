#!/usr/bin/env bash
# The three artificial resistivities of the 2018 talk on the magnetised collapse, ideal and
# non-ideal: Price et al. 2018 (v_sig = |v_ab × r̂|, α_B = 1), Tricco & Price 2013 (α_B from
# h|∇B|/|B|, each side its own α v_sig) and its alternate averaging (α and v_sig averaged over the
# pair). Runs the two collapse scenes (default: the ~8 000-particle CI versions) with each, and
# collects their `result` lines into one CSV and a Markdown table (threshold times in t/t_ff,
# |B| at ρ_max in gauss, particle-steps, CPU seconds).
#
#     examples/collapse_resistivity.sh [size] [threads]     # size: 8k (default) or full
#
# Output: out/collapse_resistivity/<size>/results.csv and table.md, and each run's log and dumps.
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-8k}
threads=${2:-2}
case "$size" in
8k) suffix="_8k" ;;
full) suffix="" ;;
*) echo "size must be 8k or full, not '$size'" >&2; exit 2 ;;
esac
cargo build --release --quiet
bin=target/release/nimhd
top=out/collapse_resistivity/$size
mkdir -p "$top"
csv=$top/results.csv
echo "mhd,resistivity,key,value" > "$csv"
for mhd in ideal nimhd; do
  base=examples/scenes/collapse_${mhd}${suffix}.toml
  grep -q '^resistivity = { type = "price2018", alpha_b = 1.0 }$' "$base" \
    || { echo "$base: resistivity line not found (patch would not apply)" >&2; exit 1; }
  for res in price2018 tricco_price2013 tricco_price2013_averaged; do
    case $res in
    price2018) line='resistivity = { type = "price2018", alpha_b = 1.0 }' ;;
    *) line="resistivity = { type = \"$res\", alpha_max = 1.0 }" ;;
    esac
    dir=$top/${mhd}_$res
    mkdir -p "$dir"
    scene=$dir/scene.toml
    sed -e "s|^resistivity = { type = \"price2018\", alpha_b = 1.0 }\$|$line|" \
        -e "s|^dir = .*|dir = \"$dir\"|" "$base" > "$scene"
    grep -qF "$line" "$scene" || { echo "$scene: patch did not apply" >&2; exit 1; }
    grep -qF "dir = \"$dir\"" "$scene" || { echo "$scene: output patch did not apply" >&2; exit 1; }
    echo "== $mhd, $res" >&2
    "$bin" run "$scene" --threads "$threads" > "$dir/run.out" 2>&1 \
      || { echo "$mhd $res failed: see $dir/run.out" >&2; tail -5 "$dir/run.out" >&2; exit 1; }
    grep '^result ' "$dir/run.out" | sed -e 's/^result //' -e 's/ = /,/' \
      | sed -e "s/^/$mhd,$res,/" >> "$csv"
  done
done
python3 - "$csv" "$top/table.md" <<'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
runs = []
for r in rows:
    k = (r["mhd"], r["resistivity"])
    if k not in runs:
        runs.append(k)
keys = []
for r in rows:
    if r["key"] not in keys:
        keys.append(r["key"])
val = {(r["mhd"], r["resistivity"], r["key"]): r["value"] for r in rows}
with open(sys.argv[2], "w") as f:
    f.write("| quantity | " + " | ".join(f"{m} {res}" for m, res in runs) + " |\n")
    f.write("|---|" + "---|" * len(runs) + "\n")
    for k in keys:
        cells = []
        for m, res in runs:
            v = val.get((m, res, k), "")
            try:
                cells.append(f"{float(v):.4g}")
            except ValueError:
                cells.append(v)
        f.write(f"| {k} | " + " | ".join(cells) + " |\n")
print(open(sys.argv[2]).read())
EOF
