#!/usr/bin/env bash
# A paper-style comparison of outer loops for computed-torque control: MPC
# (the paper's tuning) against PD, PID and LQR on the same reference, on a
# matched model and with a 2 kg payload the controller does not know, plus
# the MPC at h = 1 ms, p = 1500 (experiments/fast.toml) on both plants.
#
#   experiments/compare_outer_loops.sh            # writes runs/compare-outer-loops/
#
# Environment: PUMA_MPC (the binary; default target/release/puma-mpc, built
# if missing), REF (default data/steps.csv), OUT (default
# runs/compare-outer-loops). The table is computed from each run's
# trajectory.csv with awk and sort (no other tools needed) and written to
# $OUT/table.md as well as printed.
set -euo pipefail
cd "$(dirname "$0")/.."

BIN=${PUMA_MPC:-target/release/puma-mpc}
REF=${REF:-data/steps.csv}
OUT=${OUT:-runs/compare-outer-loops}
if [ ! -x "$BIN" ]; then
    cargo build --release --quiet
fi
mkdir -p "$OUT"

table="$OUT/table.md"
{
    echo "| plant | outer loop | RMS e1..e6 [mrad] | max abs e [mrad] | max abs u [rad/s²] | max abs τ [N·m] | QP median / max [µs] |"
    echo "|---|---|---|---|---|---|---|"
} > "$table"

# One row of the table from a run directory: RMS and max |e|, max |u|,
# max |τ| from trajectory.csv, and the QP time median / max (sort -g).
row() {
    local label=$1 outer=$2 dir=$3 qp="–"
    if [ "$outer" != "${outer#mpc}" ]; then
        qp=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "qp_us") c = i; next } { print $c }' \
                "$dir/trajectory.csv" | sort -g |
             awk '{ v[NR] = $1 } END { m = (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2;
                                      printf "%.1f / %.1f", m, v[NR] }')
    fi
    awk -F, -v plant="$label" -v outer="$outer" -v qp="$qp" '
        NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
        {
            n++
            for (j = 1; j <= 6; j++) {
                e = $col["e" j]; sq[j] += e * e
                a = e < 0 ? -e : e; if (a > emax) emax = a
                u = $col["u" j]; u = u < 0 ? -u : u; if (u > umax) umax = u
                t = $col["tau" j]; t = t < 0 ? -t : t; if (t > tmax) tmax = t
            }
        }
        END {
            rms = ""
            for (j = 1; j <= 6; j++) rms = rms sprintf("%s%.3f", j > 1 ? ", " : "", 1000 * sqrt(sq[j] / n))
            printf "| %s | %s | %s | %.3f | %.2f | %.1f | %s |\n", plant, outer, rms, 1000 * emax, umax, tmax, qp
        }' "$dir/trajectory.csv" >> "$table"
}

for scenario in matched payload; do
    case $scenario in
        matched) config=experiments/paper.toml; label="matched model" ;;
        payload) config=experiments/paper-payload.toml; label="2 kg payload unknown to the controller" ;;
    esac
    for outer in mpc pd pid lqr; do
        dir="$OUT/$scenario-$outer"
        "$BIN" simulate --config "$config" --ref "$REF" --outer "$outer" --out "$dir" --force > /dev/null
        row "$label" "$outer" "$dir"
    done
done
# What a faster computer buys (the paper's Conclusions): h = 1 ms, p = 1500.
for scenario in matched payload; do
    case $scenario in
        matched) config=experiments/fast.toml; label="matched model" ;;
        payload) config=experiments/paper-payload.toml; label="2 kg payload unknown to the controller" ;;
    esac
    dir="$OUT/$scenario-mpc-fast"
    # fast.toml's h and p on the scenario's plant (the flags override the file).
    "$BIN" simulate --config "$config" --h 0.001 --p 1500 --ref "$REF" \
        --outer mpc --out "$dir" --force > /dev/null
    row "$label" "mpc, h = 1 ms, p = 1500" "$dir"
done
cat "$table"
