# PostGIS as the layer store, shared by every replica:
#   STON_ADMIN_TOKEN=... POSTGRES_PASSWORD=... \
#     docker compose -f docker/compose.yaml -f docker/compose.postgis.yaml up --build
services:
  postgis:
    image: postgis/postgis:15-3.4
    environment:
      POSTGRES_USER: ston
      POSTGRES_DB: ston
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes:
      - ston-postgis:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "ston", "-d", "ston"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped
  ston:
    environment:
      STON_DATABASE_URL: postgresql://ston:${POSTGRES_PASSWORD}@postgis:5432/ston
    depends_on:
      postgis: {condition: service_healthy}

volumes:
  ston-postgis:
