#!/bin/sh
# Copy the node firmware and the core's WT901/CAN codecs into the sketch's src/ folder, which
# the Arduino IDE and arduino-cli compile with the sketch. Run again after changing them.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../../../.." && pwd)
src="$here/snakesense_node/src"
rm -rf "$src"
mkdir -p "$src/snakesense"
cp "$repo/firmware/node/include/node.h" "$repo/firmware/node/src/node.c" \
   "$repo/core/src/ss_wt901.c" "$repo/core/src/ss_can.c" "$src/"
cp "$repo/core/include/snakesense/ss_types.h" "$repo/core/include/snakesense/ss_wt901.h" \
   "$repo/core/include/snakesense/ss_can.h" "$src/snakesense/"
echo "copied into $src"
