#!/usr/bin/env bash
# The README's two commands, and what CI runs:
#   tools/dev.sh demo   install, build, run the main job on the built-in default
#   tools/dev.sh test   install, build, run the whole test suite, then the real-time plumbing's
#                       tests (tests/rt) again under ThreadSanitizer in a small second build
# Works as root on a fresh Debian 12 machine (tools/install-deps.sh installs what is missing).
set -euo pipefail
cd "$(dirname "$0")/.."
what="${1:-}"
case "$what" in demo|test) ;; *) echo "usage: tools/dev.sh demo|test" >&2; exit 2 ;; esac

bash tools/install-deps.sh
build="${TROCAR_BUILD_DIR:-build}"
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$build" -j"$(nproc)"

case "$what" in
  demo)
    # Simulate a short laparoscopy (instruments, a 1 s occlusion), run the odometry (V4) over
    # it and print its accuracy against the exact ground truth.
    seq="$build"/demo-sequence
    "$build"/bin/trocar simulate --scenario occlusion --seconds 5 --resolution 960x540 \
      --out "$seq" --force
    "$build"/bin/trocar replay "$seq" --variant V4 --out "$build"/demo-v4.tum
    "$build"/bin/trocar eval --gt "$seq" --est "$build"/demo-v4.tum --plot "$build"/demo-plots
    ;;
  test)
    ctest --test-dir "$build" --output-on-failure -j"$(nproc)" --timeout 900
    tsan="$build-tsan"
    cmake -S . -B "$tsan" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTROCAR_SANITIZE=thread \
      -DTROCAR_RT_ONLY=ON >/dev/null
    cmake --build "$tsan" -j"$(nproc)"
    ctest --test-dir "$tsan" --output-on-failure -j"$(nproc)" --timeout 900
    ;;
esac
