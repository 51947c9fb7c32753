# The omnitwin server: the twin of the omnidirectional robot, served over Zenoh.
#
# Build from the repository's root (the build context is the repository; the root's
# .dockerignore keeps it to the package):
#   docker build -f docker/Dockerfile -t omnitwin .
# Any builder works (BuildKit, the legacy builder, podman with --format docker to keep the
# health check); nothing is pulled but the base image. Offline, or on another base image of
# Python 3.11: --build-arg BASE=IMAGE (docker/smoke.sh makes a stand-in with debootstrap).
# Run (Zenoh on 7447; the health check asks the twin's info queryable where OMNITWIN_LISTEN says):
#   docker run --rm -p 127.0.0.1:7447:7447 omnitwin
#   docker run --rm -p 127.0.0.1:9000:9000 -e OMNITWIN_LISTEN=tcp/0.0.0.0:9000 omnitwin --robots 10 --no-viewer
#   docker run --rm --read-only --tmpfs /tmp -p 127.0.0.1:7447:7447 omnitwin
# docker/compose.yaml runs it with a Zenoh router and the hardware bridge, secure profile.
ARG BASE=python:3.11-slim-bookworm
FROM ${BASE}

# OMNITWIN_LISTEN: where `omnitwin serve` listens unless --listen says otherwise, and where the
# health check connects (its wildcard address as loopback). OMNITWIN_CACHE_DIR: the simulator's
# compiled kernels, built below; a user who cannot write there (another uid, a read-only root)
# starts from a copy in the temporary directory, or compiles in memory if none is writable.
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    OMNITWIN_LISTEN=tcp/0.0.0.0:7447 \
    OMNITWIN_CACHE_DIR=/var/cache/omnitwin

# An unprivileged user owns nothing but its home, the kernel cache and the mount points of the
# secure profile's certificates (docker/compose.yaml's volumes take this ownership); the package
# is installed by root.
RUN useradd --create-home --uid 10001 --user-group --shell /usr/sbin/nologin twin \
    && mkdir -p /certs /secure/router /secure/twin /secure/bridge /var/cache/omnitwin \
    && chown twin:twin /certs /secure/router /secure/twin /secure/bridge /var/cache/omnitwin

WORKDIR /src
COPY pyproject.toml README.md docker/constraints.txt ./
COPY twin ./twin
RUN pip install --constraint constraints.txt . && rm -rf /src

USER twin
WORKDIR /home/twin
# Compile the simulator's kernels now, not at every start; readable by any user.
RUN python -m twin.sim.compiled && chmod -R a+rX /var/cache/omnitwin

# 7447: Zenoh (state, commands, info); 8080: the browser viewer, when enabled.
EXPOSE 7447 8080

HEALTHCHECK --interval=15s --timeout=10s --start-period=20s --retries=3 \
    CMD ["omnitwin", "health", "--timeout", "5"]

ENTRYPOINT ["omnitwin", "serve"]
CMD ["--no-viewer"]
