# syntax=docker/dockerfile:1
# The omnitwin server: the twin of the omnidirectional robot, served over Zenoh.
#
# Build from the repository's root (the build context is the repository):
#   docker build -f docker/Dockerfile -t omnitwin .
# Run (Zenoh on 7447; the container's health check asks the twin's info queryable):
#   docker run --rm -p 7447:7447 omnitwin
#   docker run --rm -p 7447:7447 omnitwin --listen tcp/0.0.0.0:7447 --robots 10 --no-viewer
# docker/compose.yaml runs it with a Zenoh router and the hardware bridge, secure profile.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# An unprivileged user owns nothing but its home and the mount points of the secure profile's
# certificates (docker/compose.yaml's volumes take this ownership); the package is installed by root.
RUN useradd --create-home --uid 10001 --user-group --shell /usr/sbin/nologin twin \
    && mkdir -p /certs /secure/router /secure/twin /secure/bridge \
    && chown twin:twin /certs /secure/router /secure/twin /secure/bridge

WORKDIR /src
COPY pyproject.toml README.md ./
COPY twin ./twin
RUN pip install . && rm -rf /src

USER twin
WORKDIR /home/twin
# Compile the simulator's kernels into the user's cache now, not at the first start.
RUN python -m twin.sim.compiled

# 7447: Zenoh (state, commands, info); 8080: the browser viewer, when enabled.
EXPOSE 7447 8080

HEALTHCHECK --interval=15s --timeout=10s --start-period=20s --retries=3 \
    CMD ["omnitwin", "health", "--connect", "tcp/127.0.0.1:7447", "--timeout", "5"]

ENTRYPOINT ["omnitwin", "serve"]
CMD ["--listen", "tcp/0.0.0.0:7447", "--no-viewer"]
