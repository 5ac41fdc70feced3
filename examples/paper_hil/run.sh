#!/bin/sh
# The paper's HIL experiment, reproduced (docs/validation.md, "The paper's experiment"):
# simulate a minute of arbitrary movement of the n = 4 prototype read by five WT901s (the
# datasheet profile), then run the HIL validation with ground truth. Writes
# build/paper_hil/{angles.csv,truth.csv,report/} under the repository, then the float32 stand-in
# and the algorithm on the emulated MCU (when `make embedded` has built it). SEED=N to vary.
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

# The paper's board itself: the algorithm in the HIL firmware on an emulated STM32F405 (QEMU), in
# float, every frame over its UART (docs/validation.md, "The algorithm on the MCU"). Needs the
# image of `make embedded` and qemu-system-arm; without them this step is skipped.
IMAGE=${IMAGE:-build/embedded/arm/hil_firmware_float_O2.elf}
if [ -f "$IMAGE" ] && command -v qemu-system-arm >/dev/null; then
    "$BIN/snakesense" validate hil examples/paper_hil/robot.toml --input "$OUT/angles.csv" \
        --truth "$OUT/truth.csv" --target qemu --image "$IMAGE" --report "$OUT/report_qemu" --check
    echo "report of the emulated MCU: $OUT/report_qemu/report.html (its output: $OUT/report_qemu/shape.csv)"
else
    echo "skipped the emulated MCU: needs $IMAGE (make embedded) and qemu-system-arm"
fi
