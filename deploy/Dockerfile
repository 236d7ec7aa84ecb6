# treeray: one image for the coordinator, the nodes and the CLI.
#   docker build -f deploy/Dockerfile -t treeray .      (from the repository root)
# Build stage: the same packages as a bare machine (deploy/install-deps.sh).
FROM debian:12 AS build
COPY deploy/install-deps.sh /src/deploy/install-deps.sh
RUN bash /src/deploy/install-deps.sh
COPY . /src
RUN cmake -S /src -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release \
 && cmake --build /build --target treeray treeray-node treeray-coordinator

# Runtime stage: the shared libraries the three binaries link (apt brings
# their own dependencies), the binaries, and the example scenes.
FROM debian:12-slim AS runtime
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libabsl20220623 libassimp5 libembree3-3 libgrpc++1.51 libgrpc29 libopenimageio2.4 \
      libpng16-16 libprotobuf32 libtinyobjloader2rc10 \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/treeray --create-home treeray
COPY --from=build /build/bin/treeray /build/bin/treeray-node /build/bin/treeray-coordinator /build/bin/libtreeray_image_io.so /usr/local/bin/
COPY --from=build /src/scenes /scenes
USER treeray
WORKDIR /var/lib/treeray
EXPOSE 7000 7100
# Asks the daemon's gRPC health service; TREERAY_HEALTH_ADDR names the
# port it serves (7000 for nodes, 7100 for the coordinator).
ENV TREERAY_HEALTH_ADDR=127.0.0.1:7000
HEALTHCHECK --interval=10s --timeout=5s --start-period=10s --retries=3 \
  CMD ["sh", "-c", "treeray health \"$TREERAY_HEALTH_ADDR\""]
ENTRYPOINT ["treeray-node"]
