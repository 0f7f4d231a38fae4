# Multi-stage build of trocar on Debian 12 with the project's own package list.
#   docker build -t trocar .
#   docker run --rm trocar                      # the demo: simulate a sequence, read it back
# Real hardware (once the drivers land): pass the grabbers and the BlueZ socket through, e.g.
#   --device /dev/video0 --device /dev/video1 -v /run/dbus:/run/dbus:ro
FROM debian:12 AS build
COPY tools/install-deps.sh /src/tools/install-deps.sh
RUN bash /src/tools/install-deps.sh --build-only
COPY . /src
RUN cmake -S /src -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTROCAR_WERROR=OFF \
 && cmake --build /build -j"$(nproc)" --target trocar trocar-bench

FROM debian:12
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends libopencv-core406 libopencv-imgproc406 \
      libopencv-imgcodecs406 libopencv-video406 libopencv-features2d406 libopencv-calib3d406 \
      libyaml-cpp0.7 libspdlog1.10 libfmt9 \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --create-home --home-dir /var/lib/trocar trocar
COPY --from=build /build/bin/ /usr/local/bin/
USER trocar
WORKDIR /var/lib/trocar
CMD ["sh", "-c", "trocar simulate --scenario occlusion --seconds 5 --resolution 960x540 --out demo --force --quiet && trocar info demo"]
