#!/bin/sh
# The calibration acceptance figure (docs/calibration.md): for each seed, simulate the n = 4 robot
# of robot.toml with the WT901 profile and 2 deg random mounting errors (profile.toml), 3 s still
# in the reference pose then 30 s of random motion; calibrate it three ways (the reference pose
# over the 3 s, free motion with a 1 s reference stretch, free motion alone); compute the shape
# with each calibration file; print G's mean absolute error per axis over the motion against the
# truth, and against an aligned robot (the true mountings) on the same data. SEEDS="1 2 3" to vary;
# ROBOT=examples/calibration/robot-30deg.toml for the same robot with joints of +-30 deg;
# ESTIMATOR=chain for the shapes computed by the chain estimator (docs/estimators.md) instead of direct;
# PROFILE=FILE for another sensor model than profile.toml (docs/simulation.md);
# TIMING=interpolate for every sensor's orientation interpolated to the frames' times from its samples
# before and after (calibrate and shape --interpolate --latency-ms $LATENCY_MS, default 1.2: docs/timing.md)
# instead of each frame's latest samples (TIMING=latest, the default).
# Writes build/calibration/ROBOT-PROFILE-ESTIMATOR[-interpolate]/seed-N/ under the repository (the files' names).
set -eu
cd "$(dirname "$0")/../.."
BIN=${BIN:-.venv/bin}
SEEDS=${SEEDS:-"1 2 3 4 5"}
ESTIMATOR=${ESTIMATOR:-direct}
HERE=examples/calibration
PROFILE=${PROFILE:-$HERE/profile.toml}
ROBOT=${ROBOT:-$HERE/robot.toml}
TIMING=${TIMING:-latest}
LATENCY_MS=${LATENCY_MS:-1.2}
TOP=build/calibration/$(basename "$ROBOT" .toml)-$(basename "$PROFILE" .toml)-$ESTIMATOR
case $TIMING in
    latest) T="" ;;
    interpolate) T="--interpolate --latency-ms $LATENCY_MS"; TOP=$TOP-interpolate ;;
    *) echo "TIMING must be latest or interpolate, not $TIMING" >&2; exit 2 ;;
esac
for SEED in $SEEDS; do
    OUT=$TOP/seed-$SEED
    rm -rf "$OUT"
    mkdir -p "$OUT"
    "$BIN/snakesense" simulate "$ROBOT" --profile "$PROFILE" --motion random --still 3 \
        --seconds 30 --seed "$SEED" -o "$OUT/angles.csv" --truth "$OUT/truth.csv" --quiet
    "$BIN/snakesense" calibrate "$ROBOT" --input "$OUT/angles.csv" --window 0:3 $T \
        -o "$OUT/reference.toml" --quiet
    "$BIN/snakesense" calibrate "$ROBOT" --input "$OUT/angles.csv" --method motion --window 3: $T \
        --reference 1:2 -o "$OUT/motion-reference.toml" --quiet
    # without a reference the output states its assumptions (motion.txt); it may refuse (too little motion)
    "$BIN/snakesense" calibrate "$ROBOT" --input "$OUT/angles.csv" --method motion --window 3: $T \
        -o "$OUT/motion.toml" > "$OUT/motion.txt" 2>&1 || true
    "$BIN/python" $HERE/table.py aligned "$ROBOT" "$PROFILE" "$SEED" "$OUT/aligned.toml"
    "$BIN/snakesense" shape "$ROBOT" "$OUT/angles.csv" -o "$OUT/shape-none.csv" --estimator "$ESTIMATOR" $T --quiet
    for CAL in aligned reference motion-reference motion; do
        [ -f "$OUT/$CAL.toml" ] || continue
        "$BIN/snakesense" shape "$ROBOT" "$OUT/angles.csv" --calibration "$OUT/$CAL.toml" \
            --estimator "$ESTIMATOR" $T -o "$OUT/shape-$CAL.csv" --quiet
    done
done
"$BIN/python" $HERE/table.py table "$TOP" $SEEDS
