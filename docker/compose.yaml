# docker compose -f docker/compose.yaml up --build
# With PostGIS as the layer store: add -f docker/compose.postgis.yaml.
# Published on loopback only; put a reverse proxy in front to serve others.
services:
  ston:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: ston-service:0.1.0
    ports:
      - "127.0.0.1:8000:8000"
    environment:
      # A JSON list of the origins whose pages may call the API, e.g. '["https://maps.example.com"]'.
      STON_CORS_ORIGINS: "[]"
      # Layer writes (PUT/DELETE /v1/layers) need this bearer token.  Compose refuses to
      # start without one: an empty token must never be the one that opens writes.
      STON_ADMIN_TOKEN: ${STON_ADMIN_TOKEN:?set STON_ADMIN_TOKEN to a long random token, such as openssl rand -hex 32 makes}
    # The service runs a worker per core it may use: this limit sets how many.
    cpus: 2
    read_only: true
    tmpfs: [/tmp]
    volumes:
      - ston-layers:/var/lib/ston  # the embedded GeoPackage store
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    restart: unless-stopped
    stop_grace_period: 45s
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2)"]
      interval: 15s
      timeout: 3s
      retries: 3
      start_period: 10s

volumes:
  ston-layers:
