services:
  ston:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: ston-service:latest
    ports:
      - "8000:8000"
    environment:
      STON_WORKERS: "2"
      STON_MAX_IN_FLIGHT: "8"
      STON_CORS_ORIGINS: '["*"]'
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2)"]
      interval: 15s
      timeout: 3s
      retries: 3
      start_period: 10s
