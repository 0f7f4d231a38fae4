#!/usr/bin/env bash
# The README's commands, and what CI runs:
#   tools/dev.sh demo   install, build, run trocard on the built-in live simulator for 10 s
#   tools/dev.sh test   install, build, run the whole test suite, then the real-time plumbing's
#                       tests (tests/rt) again under ThreadSanitizer in a small second build,
#                       then the MetaWear codec's and USB framing's libFuzzer targets, 35 s each
#                       (tests/fuzz/run.sh, clang with ASan/UBSan in build-fuzz/)
#   tools/dev.sh image  build the Dockerfile with podman (no Docker daemon needed), then run the
#                       demo and the config checks in the image (docs/container.md)
# Works as root on a fresh Debian 12 machine (tools/install-deps.sh installs what is missing).
set -euo pipefail
cd "$(dirname "$0")/.."
what="${1:-}"
case "$what" in demo|test|image) ;; *) echo "usage: tools/dev.sh demo|test|image" >&2; exit 2 ;; esac

# ---- tools/dev.sh image ------------------------------------------------------------------
# podman + buildah as root, overlay storage, runc; settings in tools/container/ (not /etc).
# The base image `debian:12` is made here once with mmdebstrap from the host's own Debian
# mirror (no registry is reachable) and imported as docker.io/library/debian:12, which is what
# `FROM debian:12` resolves to; builds never pull. It, the layer cache and the build's cache
# mounts (apt, ccache; /var/tmp/buildah-cache/) stay in podman's storage across runs and clones.
image_tag="${TROCAR_IMAGE:-localhost/trocar:latest}"
image_build_tag="${TROCAR_IMAGE_BUILD:-localhost/trocar-build:latest}"  # the build stage, kept
image_base=docker.io/library/debian:12

# What is checked in the image (the Dockerfile copies every config/*.yaml to /etc/trocar/):
# configs trocard runs for their run.seconds, each to exit 0 with a summary, and configs
# `trocard --check-config` must accept (exit 0).
image_run_configs=(trocard-demo.yaml trocard-live-emulated.yaml)
image_check_configs=(trocard.yaml trocard-live-emulated.yaml)

image_step() {  # print, then run; a failure fails the script (set -e)
  echo "image: $*" >&2
  "$@"
}

image_id=""     # set by image_main from the build's --iidfile: exactly the image just built
image_run() {  # a command in a throwaway container of the image: no network but loopback
  image_step podman run --rm --pull=never --network none "$image_id" "$@"
}

image_tools() {
  local p missing=()
  for p in podman buildah runc mmdebstrap; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  echo "image: installing ${missing[*]}" >&2
  local SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

# The host's Debian sources (the only mirror reachable), one file per argument for mmdebstrap;
# other vendors' repositories (e.g. a cloud SDK) are left out. TROCAR_IMAGE_MIRROR overrides.
image_sources() {
  if [ -n "${TROCAR_IMAGE_MIRROR:-}" ]; then echo "$TROCAR_IMAGE_MIRROR"; return; fi
  local f
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do
    [ -s "$f" ] || continue
    case "$f" in
      *.sources) grep -Eq '^URIs:.*debian' "$f" && grep -Eq '^Suites:.*bookworm' "$f" && echo "$f" ;;
      *) grep -Eq '^[[:space:]]*deb[[:space:]].*debian.*[[:space:]]bookworm' "$f" && echo "$f" ;;
    esac
  done
}

image_base_create() {
  podman image exists "$image_base" && return 0
  local sources=() opts=() f
  mapfile -t sources < <(image_sources)
  [ ${#sources[@]} -gt 0 ] || { echo "image: no Debian bookworm source in /etc/apt" >&2; exit 1; }
  # The host's way to its mirror (a proxy; Check-Valid-Until/Check-Date off for a snapshot
  # mirror) applies in the base image too, so apt inside the build reaches it the same way.
  for f in /etc/apt/apt.conf /etc/apt/apt.conf.d/*; do
    [ -f "$f" ] && grep -Eq '^[[:space:]]*Acquire::(.*Proxy|Check-Valid-Until|Check-Date)' "$f" \
      && opts+=(--aptopt="$f")
  done
  grep -hq 'https://' "${sources[@]}" 2>/dev/null && opts+=(--include=ca-certificates)
  echo "image: base image $image_base from ${sources[*]} (mmdebstrap --variant=minbase)" >&2
  local tar; tar="$(mktemp --suffix=.tar)"
  image_step mmdebstrap --variant=minbase --format=tar "${opts[@]}" bookworm "$tar" "${sources[@]}"
  image_step podman import --change 'CMD ["bash"]' "$tar" "$image_base"
  rm -f "$tar"
}

image_main() {
  image_tools
  export CONTAINERS_CONF="$PWD/tools/container/containers.conf"
  export CONTAINERS_STORAGE_CONF="$PWD/tools/container/storage.conf"
  local t0 t1; t0=$(date +%s)
  image_base_create
  t1=$(date +%s)
  # The build stage gets a tag of its own, so that pruning untagged images (each source change
  # leaves a 1.7 GB build stage behind) never drops the cached package-install layers.
  local build=(podman build --pull=never --network host --layers -f Dockerfile)
  image_step "${build[@]}" --target build -t "$image_build_tag" .
  # podman build can exit 0 when killed: the image to check is the one its --iidfile names.
  local iid; iid="$(mktemp)"
  image_step "${build[@]}" --iidfile "$iid" -t "$image_tag" .
  image_id="$(cat "$iid")"; rm -f "$iid"
  [ -n "$image_id" ] || { echo "image: podman build wrote no image id" >&2; exit 1; }
  image_step podman image prune -f >/dev/null
  echo "image: base $(( t1 - t0 )) s, build $(( $(date +%s) - t1 )) s" >&2

  # (1) The demo (the image's CMD: 10 s on the built-in live simulator) and any other config in
  # image_run_configs: exit 0 and a summary.
  local c out; out="$(mktemp)"
  for c in "${image_run_configs[@]}"; do
    image_run trocard --config "/etc/trocar/$c" 2>&1 | tee "$out"
    grep -q '^trocard summary' "$out" || { echo "image: $c: no summary" >&2; exit 1; }
  done
  rm -f "$out"
  # (2), (3) Configs the daemon must accept (image_check_configs above).
  for c in "${image_check_configs[@]}"; do
    image_run trocard --check-config "/etc/trocar/$c"
  done
  echo "image: $image_tag built and checked in $(( $(date +%s) - t0 )) s" >&2
}

if [ "$what" = image ]; then
  image_main
  exit 0
fi
# ---- end of tools/dev.sh image -----------------------------------------------------------

bash tools/install-deps.sh
# A full build's objects are ~0.3 GB in ccache (debug sections compressed); 1 GB keeps a few
# configurations without filling a small CI disk (ccache's default cap is 5 GB).
export CCACHE_MAXSIZE="${CCACHE_MAXSIZE:-1G}"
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
    # Any crash, leak, timeout or sanitizer report fails the run (set -e); the input that
    # caused it is kept in build-fuzz/artifacts/.
    echo "dev.sh test: fuzzing the MetaWear codec and the USB framing, 35 s each (tests/fuzz/run.sh)"
    tests/fuzz/run.sh 35
    ;;
esac
