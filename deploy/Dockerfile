# treeray's daemons: one image for the coordinator and the nodes.
#   deploy/make-base-image.sh                           (once, where no registry is reachable)
#   docker build -f deploy/Dockerfile -t treeray .      (from the repository root)
# The CLI runs on the host (or anywhere the binaries are built); the image
# holds `treeray` only for its `health` probe, which needs no image library.
#
# Build stage: the packages the three binaries need, no tests, no
# OpenImageIO (deploy/install-deps.sh daemons).
FROM debian:12 AS build
# What the compose test prunes after itself (tests/docker/compose_test.sh).
LABEL treeray.stage=build
COPY deploy/install-deps.sh /src/deploy/install-deps.sh
RUN bash /src/deploy/install-deps.sh daemons
COPY . /src
RUN cmake -S /src -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTREERAY_TESTS=OFF -DTREERAY_IMAGE_IO=OFF \
 && cmake --build /build --target treeray treeray-node treeray-coordinator

# Runtime stage: the shared libraries the three binaries link (apt brings
# their own dependencies) and the binaries.
FROM debian:12-slim AS runtime
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libabsl20220623 libassimp5 libembree3-3 libgrpc++1.51 libgrpc29 \
      libpng16-16 libprotobuf32 libtinyobjloader2rc10 libcivetweb1 \
 && apt-get clean \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin \
 && useradd --system --uid 10001 --home-dir /var/lib/treeray --create-home treeray
COPY --from=build /build/bin/treeray /build/bin/treeray-node /build/bin/treeray-coordinator /usr/local/bin/
USER treeray
WORKDIR /var/lib/treeray
EXPOSE 7000 7100
# Asks the daemon's gRPC health service; TREERAY_HEALTH_ADDR names the
# port it serves (7000 for nodes, 7100 for the coordinator).
ENV TREERAY_HEALTH_ADDR=127.0.0.1:7000
HEALTHCHECK --interval=10s --timeout=5s --start-period=10s --retries=3 \
  CMD ["sh", "-c", "treeray health \"$TREERAY_HEALTH_ADDR\""]
ENTRYPOINT ["treeray-node"]
