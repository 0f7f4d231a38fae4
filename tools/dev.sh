#!/usr/bin/env bash
# The README's two commands, and what CI runs:
#   tools/dev.sh demo   install, build, run trocard on the built-in live simulator for 10 s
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
    # The daemon on its built-in source, the live simulator (960x540, a 2 s clip played back
    # and forth, 10 s): poses to shared memory and OpenIGTLink, then the summary with the
    # accuracy against the simulator's exact ground truth.
    "$build"/bin/trocard --config config/trocard-demo.yaml --trajectory "$build"/demo-trocard.tum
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
