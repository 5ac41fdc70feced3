#!/usr/bin/env bash
# Fuzz the WT901 parser and the CAN codecs (core/fuzz/fuzz_wt901.c) with libFuzzer under
# ASan + UBSan for a bounded time, from a seed corpus of encoded packets.
#
#   core/fuzz/run.sh            # 60 s
#   FUZZ_SECONDS=300 core/fuzz/run.sh
#
# Needs clang with libFuzzer; installs Debian's clang with apt-get when missing and run as
# root (CI). Builds into build/fuzz/ (git-ignored); new inputs found are kept in
# build/fuzz/corpus for the next run, a crash leaves build/fuzz/crash-* and exits non-zero.
set -euo pipefail
cd "$(dirname "$0")/../.."
seconds="${FUZZ_SECONDS:-60}"
out=build/fuzz

if ! command -v clang >/dev/null; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && apt-get install -y -qq clang >/dev/null
  else
    echo "run.sh: clang (with libFuzzer) is needed: apt-get install clang" >&2
    exit 2
  fi
fi

mkdir -p "$out/corpus" "$out/seeds"
sources=(core/src/ss_wt901.c core/src/ss_can.c core/src/ss_types.c)
clang -std=c99 -O1 -Icore/include core/fuzz/make_seeds.c "${sources[@]}" -o "$out/make_seeds"
"$out/make_seeds" "$out/seeds"
cp testdata/wt901/*.bin "$out/seeds/" 2>/dev/null || true
clang -std=c99 -g -O1 -fno-omit-frame-pointer -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
  -Icore/include core/fuzz/fuzz_wt901.c "${sources[@]}" -o "$out/fuzz_wt901"

echo "run.sh: fuzzing for ${seconds} s"
"$out/fuzz_wt901" -max_total_time="$seconds" -max_len=4096 -timeout=10 -rss_limit_mb=2048 \
  -print_final_stats=1 -artifact_prefix="$out/" "$out/corpus" "$out/seeds"
