# The STON route service.  Build from the repository root:
#   docker build -f docker/Dockerfile -t ston-service .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    # One solver thread per worker process: BLAS must not oversubscribe the cores.
    OMP_NUM_THREADS=1 \
    OPENBLAS_NUM_THREADS=1 \
    STON_HOST=0.0.0.0 \
    STON_PORT=8000 \
    STON_WORKERS=2

WORKDIR /app
COPY pyproject.toml README.md ./
COPY ston_core ./ston_core
COPY service ./service
RUN pip install . && useradd --create-home --uid 10001 ston

USER ston
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=3s --start-period=10s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen(f'http://127.0.0.1:{os.environ.get(\"STON_PORT\", \"8000\")}/healthz', timeout=2)"]
# Workers, host and port come from STON_WORKERS, STON_HOST and STON_PORT.
CMD ["python", "-m", "service"]
