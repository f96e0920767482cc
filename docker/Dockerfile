# syntax=docker/dockerfile:1
#
# One image for every clearmon role of a plant: synth, simulate, monitor, api (and the
# offline commands). The entrypoint is `clearmon`; the command picks the role, e.g.
#   docker run --rm clearmon:0.1.0 monitor --machine paper-spur --log-dir /var/lib/clearmon/logs \
#       --mode client --connect tcp/router:7447
#
# Build from the repository root (the build context must be the root, see ../.dockerignore):
#   docker build -f docker/Dockerfile -t clearmon:0.1.0 .

ARG PYTHON_IMAGE=python:3.11-slim-bookworm

# ---- build: a wheel of the package (no compiler needed: pure Python) -------------------------
FROM ${PYTHON_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
COPY pyproject.toml README.md ./
COPY clearmon ./clearmon
COPY schemas ./schemas
COPY service ./service
COPY simulator ./simulator
COPY dashboard_api ./dashboard_api
RUN pip wheel --no-deps --wheel-dir /wheels .

# ---- runtime ---------------------------------------------------------------------------------
FROM ${PYTHON_IMAGE}
ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    # numba caches compiled kernels beside the package by default, which is read-only here
    NUMBA_CACHE_DIR=/tmp/numba-cache

# The dependencies (numpy, scipy, numba, eclipse-zenoh, ...) come as binary wheels from PyPI.
RUN --mount=type=bind,from=build,source=/wheels,target=/wheels \
    pip install /wheels/*.whl

# A fixed non-root uid/gid, so that volume ownership is predictable across hosts.
RUN groupadd --system --gid 10001 clearmon \
 && useradd --system --uid 10001 --gid clearmon --no-create-home \
        --home-dir /var/lib/clearmon --shell /usr/sbin/nologin clearmon \
 && mkdir -p /var/lib/clearmon/logs /var/lib/clearmon/dataset \
 && chown -R clearmon:clearmon /var/lib/clearmon

# The Zenoh client settings of a plant (client mode, retry until the router answers).
COPY docker/zenoh-client.json5 /etc/clearmon/zenoh-client.json5

USER clearmon:clearmon
WORKDIR /var/lib/clearmon
# A named volume mounted on one of these paths starts as a copy of it (owned by clearmon).

# `clearmon api` inside a container binds 0.0.0.0:8000 (publish it on 127.0.0.1 only).
EXPOSE 8000

# No HEALTHCHECK here: the image serves several roles and only the API has an HTTP probe.
# The compose file declares it for the api service (GET /healthz).
ENTRYPOINT ["clearmon"]
CMD ["--help"]
