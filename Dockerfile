# Multi-stage build of trocar on Debian 12 with the project's own package list.
# Built and checked on the development machines and in CI by `tools/dev.sh image` (podman and
# buildah, no Docker daemon there; docs/container.md): the debian:12 base is made locally with
# mmdebstrap, the image is built, then the demo and `trocard --check-config` run in it.
# With Docker elsewhere (BuildKit, the default since Docker 23, for the cache mounts below):
#   docker build -t trocar .
#   docker run --rm trocar          # the demo: trocard, built-in live simulator, 10 s, summary
#   docker run --rm trocar trocar simulate --scenario occlusion --seconds 5 --out demo --quiet
# The package names below are those installed on Debian 12 hosts, and the final stage fails the
# build if `ldd` finds a library missing. trocard comes from daemon/main.cpp.
#
# Real time. The container runs as the unprivileged user trocar, which never holds capabilities
# (Docker grants no ambient ones), so give it the rlimits instead: SCHED_FIFO up to RLIMIT_RTPRIO
# and mlockall within RLIMIT_MEMLOCK need no capability.
#   --ulimit rtprio=99 --ulimit memlock=-1
# Add --cap-add SYS_NICE --cap-add IPC_LOCK only when running as root (--user 0). Without
# these trocard warns once and runs with normal scheduling. Kernels built with
# CONFIG_RT_GROUP_SCHED also need --cpu-rt-runtime=950000 (Debian's kernel is not).
#
# Real hardware, once the drivers land (docs/daemon.md):
#   --device /dev/video0 --device /dev/video1 --group-add "$(getent group video | cut -d: -f3)"
#       the V4L2 stereo grabbers (the host's video group id: /dev/video* are group video)
#   -v /run/dbus/system_bus_socket:/run/dbus/system_bus_socket
#       BlueZ on the host, for the MetaMotion S over BLE (D-Bus system bus; the host's D-Bus
#       policy must let the container's uid talk to org.bluez)
#   --device /dev/bus/usb/BBB/DDD  (or -v /dev/bus/usb:/dev/bus/usb --device-cgroup-rule 'c 189:* rmw')
#       the MetaMotion S over USB (libusb; BBB/DDD from lsusb)
#   -v /path/to/trocard.yaml:/etc/trocar/trocard.yaml:ro ... trocard --config /etc/trocar/trocard.yaml
# Outputs: the shm pose ring is in the container's /dev/shm (--ipc host to share it with AR
# readers on the host); OpenIGTLink listens on the container's 127.0.0.1 by default, so for
# 3D Slicer on the host use --network host, or bind 0.0.0.0 with an allowlist and -p 18944:18944.
#
# Caches (what makes a rebuild quick): apt's lists and downloaded packages, and ccache, live in
# cache mounts that outlive the image; the layers up to the package install are reused while
# tools/install-deps.sh is unchanged. .dockerignore keeps build trees and .git out of COPY.
FROM debian:12 AS build
# Keep downloaded packages for the apt cache mount (Docker's debian image deletes them).
RUN rm -f /etc/apt/apt.conf.d/docker-clean \
 && echo 'Binary::apt::APT::Keep-Downloaded-Packages "true";' >/etc/apt/apt.conf.d/keep-cache
COPY tools/install-deps.sh /src/tools/install-deps.sh
RUN --mount=type=cache,id=trocar-apt-cache,target=/var/cache/apt \
    --mount=type=cache,id=trocar-apt-lists,target=/var/lib/apt/lists \
    bash /src/tools/install-deps.sh --build-only
COPY . /src
# The programs only: no test is built, so the test-only OpenIGTLink oracle (libopenigtlink-dev,
# not in the --build-only list) is switched off rather than installed (tests/CMakeLists.txt).
ENV CCACHE_DIR=/ccache CCACHE_MAXSIZE=2G
RUN --mount=type=cache,id=trocar-ccache,target=/ccache \
    ccache -z \
 && cmake -S /src -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTROCAR_WERROR=OFF \
      -DTROCAR_IGTL_ORACLE=OFF \
 && cmake --build /build -j"$(nproc)" --target trocar trocar-bench trocard \
 && ccache -s

FROM debian:12
# Runtime libraries: OpenCV, yaml-cpp, spdlog/fmt (trocar, trocard); libsystemd0 (trocard's
# sd_notify and journal sink); libsdbus-c++1 (BlueZ) and libusb-1.0-0 (MetaMotion S over USB)
# for the IMU drivers; libjpeg62-turbo (the V4L2 driver decodes MJPEG with libjpeg);
# libbenchmark1debian (trocar-bench links libbenchmark.so); libopencv-videoio406 (trocar's
# debug view writes videos; trocard does not link it); libceres3 (core/optimization's
# window solver, in trocar_core: every binary links it).
RUN rm -f /etc/apt/apt.conf.d/docker-clean \
 && echo 'Binary::apt::APT::Keep-Downloaded-Packages "true";' >/etc/apt/apt.conf.d/keep-cache
RUN --mount=type=cache,id=trocar-apt-cache,target=/var/cache/apt \
    --mount=type=cache,id=trocar-apt-lists,target=/var/lib/apt/lists \
    apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libopencv-core406 libopencv-imgproc406 libopencv-imgcodecs406 libopencv-video406 \
      libopencv-features2d406 libopencv-calib3d406 libopencv-videoio406 libyaml-cpp0.7 \
      libspdlog1.10 libfmt9 libsystemd0 libsdbus-c++1 libusb-1.0-0 libjpeg62-turbo \
      libbenchmark1debian libceres3 \
 && useradd --system --user-group --create-home --home-dir /var/lib/trocar \
      --shell /usr/sbin/nologin trocar
COPY --from=build /build/bin/ /usr/local/bin/
# Every shipped config, so a new one in config/ is in the image without editing this file.
COPY config/*.yaml /etc/trocar/
# Fail the image build, not the first run, if a runtime library is missing.
RUN ! ldd /usr/local/bin/* | grep 'not found'
USER trocar
WORKDIR /var/lib/trocar
CMD ["trocard", "--config", "/etc/trocar/trocard-demo.yaml"]
