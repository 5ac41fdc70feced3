#!/bin/sh
# The paper's HIL experiment, reproduced (docs/validation.md, "The paper's experiment"):
# simulate a minute of arbitrary movement of the n = 4 prototype read by five WT901s (the
# datasheet profile), then run the HIL validation with ground truth. Writes
# build/paper_hil/{angles.csv,truth.csv,report/} under the repository. SEED=N to vary.
set -eu
cd "$(dirname "$0")/../.."
BIN=${BIN:-.venv/bin}
SEED=${SEED:-1}
OUT=build/paper_hil
mkdir -p "$OUT"
"$BIN/snakesense" simulate examples/paper_hil/robot.toml --motion arbitrary --seconds 60 --rate 100 \
    --seed "$SEED" -o "$OUT/angles.csv" --truth "$OUT/truth.csv"
"$BIN/snakesense" validate hil examples/paper_hil/robot.toml --input "$OUT/angles.csv" \
    --truth "$OUT/truth.csv" --report "$OUT/report" --check
echo "report: $OUT/report/report.html"

# The paper's board computes at 20 Hz, perhaps in single precision: the same algorithm in
# numpy float32 on every 5th row, compared with the virtual model through --shape.
"$BIN/python" examples/paper_hil/mcu_float32.py examples/paper_hil/robot.toml "$OUT/angles.csv" \
    -o "$OUT/shape_float32.csv" --every 5
"$BIN/snakesense" validate hil examples/paper_hil/robot.toml --input "$OUT/angles.csv" \
    --shape "$OUT/shape_float32.csv" --report "$OUT/report_float32"
echo "report of the float32 stand-in: $OUT/report_float32/report.html"
