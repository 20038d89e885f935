# The service with PostgreSQL. Inside the container it binds 0.0.0.0, so it runs in token
# mode and needs a token before its first start:
#   docker compose -f docker/compose.yaml run --build --rm rworld rworld token create --role admin --name me
#   docker compose -f docker/compose.yaml up --build
services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: rworld
      POSTGRES_PASSWORD: rworld
      POSTGRES_DB: rworld
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U rworld -d rworld"]
      interval: 5s
      timeout: 3s
      retries: 10

  rworld:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    environment:
      RWORLD_DATABASE_URL: postgresql+psycopg://rworld:rworld@db:5432/rworld
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      db:
        condition: service_healthy

volumes:
  pgdata:
