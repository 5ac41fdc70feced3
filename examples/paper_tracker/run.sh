#!/bin/sh
# The paper's end-effector experiment (Section 4.2, Figs. 12-13), reproduced without hardware
# (docs/validation.md, "The paper's tracker experiment, reproduced"): simulate a minute of arbitrary
# movement of the n = 4 prototype (examples/paper_hil/robot.toml) read by five WT901s and by a
# Polhemus Patriot with its probe on G (patriot.toml), then validate G against the Patriot in one
# command. Writes build/paper_tracker/{angles.csv,truth.csv,patriot.txt,report/}. SEED=N to vary.
set -eu
cd "$(dirname "$0")/../.."
BIN=${BIN:-.venv/bin}
SEED=${SEED:-1}
OUT=build/paper_tracker
mkdir -p "$OUT"
"$BIN/snakesense" simulate examples/paper_hil/robot.toml --motion arbitrary --seconds 60 --rate 100 \
    --seed "$SEED" -o "$OUT/angles.csv" --truth "$OUT/truth.csv" \
    --tracker "$OUT/patriot.txt" --tracker-profile examples/paper_tracker/patriot.toml
"$BIN/snakesense" validate tracker examples/paper_hil/robot.toml --input "$OUT/angles.csv" \
    --tracker "$OUT/patriot.txt" --format patriot --units cm --report "$OUT/report"
echo "report: $OUT/report/report.html"
