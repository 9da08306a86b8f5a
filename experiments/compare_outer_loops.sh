#!/usr/bin/env bash
# A paper-style comparison of outer loops for computed-torque control: MPC
# (the paper's tuning) against PD, PID and LQR on the same reference, on a
# matched model and with a 2 kg payload the controller does not know.
#
#   experiments/compare_outer_loops.sh            # writes runs/compare-outer-loops/
#
# Environment: PUMA_MPC (the binary; default target/release/puma-mpc, built
# if missing), REF (default data/steps.csv), OUT (default
# runs/compare-outer-loops). The table is computed from each run's
# trajectory.csv with awk (no other tools needed) and written to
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

for scenario in matched payload; do
    case $scenario in
        matched) config=experiments/paper.toml; label="matched model" ;;
        payload) config=experiments/paper-payload.toml; label="2 kg payload unknown to the controller" ;;
    esac
    for outer in mpc pd pid lqr; do
        dir="$OUT/$scenario-$outer"
        "$BIN" simulate --config "$config" --ref "$REF" --outer "$outer" --out "$dir" --force > /dev/null
        awk -F, -v plant="$label" -v outer="$outer" '
            NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
            {
                n++
                for (j = 1; j <= 6; j++) {
                    e = $col["e" j]; sq[j] += e * e
                    a = e < 0 ? -e : e; if (a > emax) emax = a
                    u = $col["u" j]; u = u < 0 ? -u : u; if (u > umax) umax = u
                    t = $col["tau" j]; t = t < 0 ? -t : t; if (t > tmax) tmax = t
                }
                us[n] = $col["qp_us"] + 0
            }
            END {
                rms = ""
                for (j = 1; j <= 6; j++) rms = rms sprintf("%s%.3f", j > 1 ? ", " : "", 1000 * sqrt(sq[j] / n))
                # median and max of the QP time (0 for loops without a QP)
                m = n; for (i = 1; i <= m; i++) s[i] = us[i]
                for (i = 2; i <= m; i++) { v = s[i]; k = i - 1; while (k > 0 && s[k] > v) { s[k + 1] = s[k]; k-- } s[k + 1] = v }
                med = (m % 2) ? s[(m + 1) / 2] : (s[m / 2] + s[m / 2 + 1]) / 2
                qp = (outer == "mpc") ? sprintf("%.1f / %.1f", med, s[m]) : "–"
                printf "| %s | %s | %s | %.3f | %.2f | %.1f | %s |\n", plant, outer, rms, 1000 * emax, umax, tmax, qp
            }' "$dir/trajectory.csv" >> "$table"
    done
done
cat "$table"
