# A stand-in for the eclipse/zenoh router image, for machines that cannot pull it: the omnitwin
# image's own Zenoh router (`omnitwin router`), which takes zenohd's `-c FILE` and
# `--rest-http-port none`, so docker/compose.yaml's router service runs it unchanged. Build it
# from an omnitwin image (no context needed; docker/smoke.sh does this when the pull fails):
#   docker build -t eclipse/zenoh:1.10.2 --build-arg BASE=omnitwin:latest - < docker/zenoh-router.Dockerfile
ARG BASE=omnitwin:latest
FROM ${BASE}

# The omnitwin image's health check asks for a twin; a router has none of its own.
HEALTHCHECK NONE
EXPOSE 7447
ENTRYPOINT ["omnitwin", "router"]
CMD ["--listen", "tcp/0.0.0.0:7447"]
