# SonoSpine with PostgreSQL. (No Docker engine runs on the development machines; this is for deployment.)
#
#   export POSTGRES_PASSWORD=...  SONOSPINE_SECRET_KEY=$(python3 -c 'import secrets; print(secrets.token_urlsafe(48))')
#   docker compose up --build
#
# Order: the database becomes healthy, then `migrate` runs the alembic migrations to head and exits, and only
# then does the app start (it refuses a database that is not at the code's revision). There is no default
# password anywhere: the app prints a one-time setup link for the first admin (see `docker compose logs app`).
services:
  db:
    image: postgres:15
    environment:
      POSTGRES_DB: sonospine
      POSTGRES_USER: sonospine
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes: ["pgdata:/var/lib/postgresql/data"]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U sonospine -d sonospine"]
      interval: 2s
      timeout: 3s
      retries: 30

  migrate:
    build: {context: ., dockerfile: backend/Dockerfile}
    image: sonospine:latest
    command: ["sonospine", "db", "upgrade"]
    environment: &app-env
      SONOSPINE_DATABASE_URL: postgresql+psycopg://sonospine:${POSTGRES_PASSWORD}@db:5432/sonospine
      SONOSPINE_SECRET_KEY: ${SONOSPINE_SECRET_KEY:?set SONOSPINE_SECRET_KEY}
      SONOSPINE_DATA_DIR: /data
    depends_on:
      db: {condition: service_healthy}
    restart: "no"

  app:
    image: sonospine:latest
    command: ["sonospine", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-migrate"]
    environment: *app-env
    ports: ["127.0.0.1:8000:8000"]  # put a TLS proxy in front before exposing it beyond this host
    volumes: ["artifacts:/data"]
    depends_on:
      migrate: {condition: service_completed_successfully}
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health')"]
      interval: 10s
      timeout: 5s
      retries: 5
    restart: unless-stopped

volumes:
  pgdata: {}
  artifacts: {}
