# The STON route service.  Build from the repository root:
#   docker build -f docker/Dockerfile -t ston-service .
#   buildah bud --format docker -f docker/Dockerfile -t ston-service .
#
# Three stages: the page's and the docs' libraries from npm, a virtual
# environment installed from the committed lock file, and the runtime, which
# holds neither npm nor a compiler and runs as an unprivileged user.

FROM node:22-slim AS assets
WORKDIR /src
COPY package.json package-lock.json ./
RUN npm ci --no-audit --no-fund --omit=peer
COPY scripts/vendor-assets.sh scripts/
RUN sh scripts/vendor-assets.sh node_modules /vendor

FROM python:3.11-slim AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
# Every runtime dependency at the version in the lock file (`make lock`).
COPY requirements.lock ./
RUN python -m venv /opt/ston && /opt/ston/bin/pip install --quiet --no-deps -r requirements.lock
COPY pyproject.toml README.md ./
COPY ston_core ston_core
COPY ston_plan ston_plan
COPY service service
COPY examples examples
COPY --from=assets /vendor service/static/vendor
RUN pip install --quiet hatchling==1.29.0 \
    && pip wheel --quiet --no-deps --no-build-isolation --wheel-dir /wheels . \
    && /opt/ston/bin/pip install --quiet --no-deps /wheels/*.whl
# The planner's and the core's kernels compiled here, at build time, into numba's cache: no start
# pays for it.
ENV NUMBA_CACHE_DIR=/opt/ston/numba-cache
RUN /opt/ston/bin/python -c "import ston_core, ston_plan; print(f'kernels compiled in {ston_plan.warm() + ston_core.warm():.1f} s')"

FROM python:3.11-slim
COPY --from=build /opt/ston /opt/ston
RUN useradd --uid 10001 --no-create-home --shell /usr/sbin/nologin ston \
    && mkdir -p /var/lib/ston && chown 10001:10001 /var/lib/ston \
    && chown -R 10001:10001 /opt/ston/numba-cache
ENV PATH=/opt/ston/bin:$PATH \
    NUMBA_CACHE_DIR=/opt/ston/numba-cache \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    # One solver thread per worker process: BLAS must not oversubscribe the cores.
    OMP_NUM_THREADS=1 \
    OPENBLAS_NUM_THREADS=1 \
    STON_HOST=0.0.0.0 \
    STON_PORT=8000 \
    # The embedded layer store; mount a volume here, or set STON_DATABASE_URL.
    STON_DATA_DIR=/var/lib/ston
VOLUME /var/lib/ston
WORKDIR /opt/ston
USER 10001:10001
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=3s --start-period=10s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen(f'http://127.0.0.1:{os.environ.get(\"STON_PORT\", \"8000\")}/healthz', timeout=2)"]
# Host, port and workers come from STON_HOST, STON_PORT and STON_WORKERS; the workers
# default to one per core the container may use (its cgroup CPU limit).
CMD ["python", "-m", "service"]
