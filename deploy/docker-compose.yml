# A coordinator and 7 nodes (slots 1-7) on one host. From the repository root:
#   deploy/make-base-image.sh        # where no registry is reachable
#   docker-compose -f deploy/docker-compose.yml up -d --build
#   build/bin/treeray render scenes/bunny.json -o bunny.png --coordinator 127.0.0.1:7100
# Only the coordinator's port is published; nodes reach each other on the
# compose network by service name. TREERAY_IMAGE (default treeray:latest)
# and TREERAY_PORT (the published port, default 7100) let a test run its
# own. The scenes folder (TREERAY_SCENES, default the repository's scenes/)
# is mounted read-only at /scenes in every container.
version: "3.8"

x-node: &node
  image: ${TREERAY_IMAGE:-treeray:latest}
  restart: unless-stopped
  depends_on:
    - coordinator
  environment:
    TREERAY_HEALTH_ADDR: 127.0.0.1:7000
  healthcheck:
    test: ["CMD", "treeray", "health", "127.0.0.1:7000"]
    interval: 10s
    timeout: 5s
    retries: 3
    start_period: 10s
  volumes:
    - ${TREERAY_SCENES:-../scenes}:/scenes:ro

services:
  coordinator:
    image: ${TREERAY_IMAGE:-treeray:latest}
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    entrypoint: ["treeray-coordinator"]
    command: ["--listen", "0.0.0.0:7100", "--nodes", "7"]
    restart: unless-stopped
    environment:
      TREERAY_HEALTH_ADDR: 127.0.0.1:7100
    healthcheck:
      test: ["CMD", "treeray", "health", "127.0.0.1:7100"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 5s
    ports:
      - "${TREERAY_PORT:-7100}:7100"
    volumes:
      - ${TREERAY_SCENES:-../scenes}:/scenes:ro
  node1:
    <<: *node
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node1:7000", "--coordinator", "coordinator:7100", "--slot", "1"]
  node2:
    <<: *node
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node2:7000", "--coordinator", "coordinator:7100", "--slot", "2"]
  node3:
    <<: *node
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node3:7000", "--coordinator", "coordinator:7100", "--slot", "3"]
  node4:
    <<: *node
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node4:7000", "--coordinator", "coordinator:7100", "--slot", "4"]
  node5:
    <<: *node
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node5:7000", "--coordinator", "coordinator:7100", "--slot", "5"]
  node6:
    <<: *node
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node6:7000", "--coordinator", "coordinator:7100", "--slot", "6"]
  node7:
    <<: *node
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node7:7000", "--coordinator", "coordinator:7100", "--slot", "7"]

