# The twin on a Zenoh network: a Zenoh router, the twin server and the hardware bridge.
#
#   docker compose -f docker/compose.yaml up --build
#
# Your programs connect to the router as Zenoh clients: tcp/127.0.0.1:7447 from this host
# (e.g. `omnitwin ls`); the viewer is at http://127.0.0.1:8080. Peers do not relay for one
# another through a router (Zenoh >= 1.9), so the bridge also links to the twin directly;
# clients reach both through the router. docs/deploy.md shards a fleet over several machines.
name: omnitwin

services:
  router:
    image: eclipse/zenoh:1.10.2  # match the minor version of the eclipse-zenoh Python package
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports:
      - "127.0.0.1:7447:7447"
    restart: unless-stopped

  twin:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: omnitwin:latest
    command: ["--listen", "tcp/0.0.0.0:7447", "--connect", "tcp/router:7447", "--robot-ids", "robot0",
              "--mode", "hardware", "--viewer-host", "0.0.0.0", "--viewer-port", "8080"]
    ports:
      - "127.0.0.1:8080:8080"
    depends_on:
      - router
    restart: unless-stopped
    # health check: the image's own (omnitwin health on the twin's info queryable)

  bridge:
    image: omnitwin:latest
    entrypoint: ["omnitwin", "bridge"]
    command: ["--robot", "robot0", "--connect", "tcp/router:7447", "--connect", "tcp/twin:7447"]
    depends_on:
      twin:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "omnitwin", "health", "--connect", "tcp/router:7447", "--bridge", "robot0", "--timeout", "5"]
      interval: 15s
      timeout: 10s
      start_period: 20s
      retries: 3
    restart: unless-stopped
