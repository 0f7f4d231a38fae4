#!/bin/sh
# Builds the libFuzzer targets (tests/fuzz/fuzz_*.cpp) with clang in build-fuzz and runs each for
# SECONDS_EACH seconds on a copy of its seed corpus (tests/fuzz/corpus/<target>/, left as is).
# Exits non-zero on any crash, leak, timeout or sanitizer report; their inputs are kept in
# build-fuzz/artifacts/.
set -eu
secs=${1:?usage: tests/fuzz/run.sh SECONDS_EACH}
root=$(cd "$(dirname "$0")/../.." && pwd)
build=$root/build-fuzz
mkdir -p "$build"
CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DTROCAR_FUZZ=ON -DTROCAR_IGTL_ORACLE=OFF \
  -DTROCAR_SANITIZE=fuzzer-no-link,address,undefined >"$build/cmake.log" 2>&1 ||
  { cat "$build/cmake.log"; exit 1; }
targets=
for src in "$root"/tests/fuzz/fuzz_*.cpp; do
  [ -e "$src" ] && targets="$targets $(basename "$src" .cpp)"
done
[ -n "$targets" ] || { echo "no tests/fuzz/fuzz_*.cpp"; exit 1; }
# shellcheck disable=SC2086  # one word per target
nice -n 10 ninja -C "$build" -j2 $targets

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$build/artifacts"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
status=0
for t in $targets; do
  mkdir -p "$work/$t"
  [ -d "$root/tests/fuzz/corpus/$t" ] && cp -R "$root/tests/fuzz/corpus/$t/." "$work/$t/"
  echo "== $t: ${secs} s"
  rc=0
  "$build/tests/fuzz/$t" -max_total_time="$secs" -timeout=5 -rss_limit_mb=1024 \
    -print_final_stats=1 -artifact_prefix="$build/artifacts/$t-" "$work/$t" \
    >"$work/$t.log" 2>&1 || rc=$?
  grep -E '^(#[0-9]+ +DONE|stat::number_of_executed_units|stat::peak_rss_mb)|cov:' "$work/$t.log" |
    tail -n 4
  if [ "$rc" -ne 0 ] ||
     grep -qE 'ERROR: (AddressSanitizer|LeakSanitizer|libFuzzer)|runtime error:|SUMMARY: ' \
       "$work/$t.log"; then
    echo "!! $t failed (exit $rc):"
    grep -E 'ERROR|runtime error|SUMMARY|Test unit written' "$work/$t.log" | head -n 20
    cp "$work/$t.log" "$build/artifacts/$t.log"
    status=1
  fi
done
exit $status
