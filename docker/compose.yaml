# The twin on a Zenoh network, secure profile: a Zenoh router, the twin server and the
# hardware bridge, every link TLS with mutual authentication, access rules by role.
#
#   docker compose -f docker/compose.yaml up --build      (Compose v2)
#   docker-compose -f docker/compose.yaml up --build      (Compose v1, 1.29)
# The project is named omnitwin by docker/.env (both versions read it; v1 refuses a top-level
# `name:`). The host ports and the image can be set: OMNITWIN_ZENOH_PORT (7447),
# OMNITWIN_VIEWER_PORT (8080), OMNITWIN_IMAGE (omnitwin:latest). No zenohd image at hand
# (offline)? docker/zenoh-router.Dockerfile makes a stand-in for eclipse/zenoh from this
# image's own router, `omnitwin router`, which takes zenohd's options (docs/deploy.md).
#
# The one-shot `certs` service makes a certificate authority and a certificate per role
# (omnitwin secure init) in the `certs` volume once, writes the router's Zenoh config, and
# hands each service only its own certificate and key (the CA's key stays in `certs`).
# Your programs join through the router, tls/127.0.0.1:7447 on this host, with a role's
# certificate: copy one out, e.g. the observer's and operator's (docs/deploy.md),
#   docker compose -f docker/compose.yaml cp certs:/certs ./certs     (v1: docker cp omnitwin_certs_1:/certs ./certs)
#   omnitwin ls --connect tls/127.0.0.1:7447 --secure ./certs
# The viewer, http://127.0.0.1:8080, is read-only (add --viewer-token-file to the twin's
# command to unlock it per browser). Peers do not relay for one another through a router
# (Zenoh >= 1.9), so the bridge also links to the twin directly. docs/security.md says who
# may do what; docs/deploy.md shards a fleet over several machines.
services:
  certs:
    image: ${OMNITWIN_IMAGE:-omnitwin:latest}
    entrypoint: ["sh", "-ec"]
    command:
      - |
        omnitwin secure init /certs --robots robot0 --hosts router,twin,localhost,127.0.0.1 --keep
        omnitwin secure config /certs --role router --listen tls/0.0.0.0:7447 --robots robot0 --out /secure/router/router.json5
        cp /certs/ca.pem /certs/router.pem /certs/router-key.pem /secure/router/
        cp /certs/ca.pem /certs/server.pem /certs/server-key.pem /certs/observer.pem /certs/observer-key.pem /secure/twin/
        cp /certs/ca.pem /certs/bridge-robot0.pem /certs/bridge-robot0-key.pem /certs/observer.pem /certs/observer-key.pem /secure/bridge/
    volumes:
      - certs:/certs
      - router-certs:/secure/router
      - twin-certs:/secure/twin
      - bridge-certs:/secure/bridge
    restart: "no"

  router:
    image: eclipse/zenoh:1.10.2  # match the minor version of the eclipse-zenoh Python package
    command: ["-c", "/certs/router.json5", "--rest-http-port", "none"]  # no HTTP door past the rules
    volumes:
      - router-certs:/certs:ro
    ports:
      - "127.0.0.1:${OMNITWIN_ZENOH_PORT:-7447}:7447"
    depends_on:
      certs:
        condition: service_completed_successfully
    restart: unless-stopped

  twin:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: ${OMNITWIN_IMAGE:-omnitwin:latest}
    command: ["--secure", "/certs", "--connect", "tls/router:7447",
              "--robot-ids", "robot0", "--mode", "hardware", "--viewer-host", "0.0.0.0", "--viewer-port", "8080",
              # the page a host browser opens is on the published port, which may not be 8080
              "--viewer-origin", "http://127.0.0.1:${OMNITWIN_VIEWER_PORT:-8080}",
              "--viewer-origin", "http://localhost:${OMNITWIN_VIEWER_PORT:-8080}"]
    environment:
      OMNITWIN_LISTEN: tls/0.0.0.0:7447  # serve listens there; the health check connects there
    volumes:
      - twin-certs:/certs:ro
    ports:
      - "127.0.0.1:${OMNITWIN_VIEWER_PORT:-8080}:8080"
    depends_on:
      certs:
        condition: service_completed_successfully
      router:
        condition: service_started
    healthcheck:
      test: ["CMD", "omnitwin", "health", "--secure", "/certs", "--timeout", "5"]
      interval: 15s
      timeout: 10s
      start_period: 20s
      retries: 3
    restart: unless-stopped

  bridge:
    image: ${OMNITWIN_IMAGE:-omnitwin:latest}
    entrypoint: ["omnitwin", "bridge"]
    command: ["--robot", "robot0", "--secure", "/certs", "--connect", "tls/router:7447", "--connect", "tls/twin:7447"]
    volumes:
      - bridge-certs:/certs:ro
    depends_on:
      twin:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "omnitwin", "health", "--connect", "tls/router:7447", "--secure", "/certs", "--bridge", "robot0",
             "--timeout", "5"]
      interval: 15s
      timeout: 10s
      start_period: 20s
      retries: 3
    restart: unless-stopped

volumes:
  certs:
  router-certs:
  twin-certs:
  bridge-certs:
