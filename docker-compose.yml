# Scale-out deployment: PostgreSQL, the API server, and one simulated-rig worker.
# Add more `worker-*` services (or `--scale worker=N`) to grow a simulated rig pool.
services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: roadlab
      POSTGRES_PASSWORD: roadlab
      POSTGRES_DB: roadlab
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U roadlab"]
      interval: 5s
      retries: 10
  server:
    build: .
    environment:
      ROADLAB_DATABASE_URL: postgresql://roadlab:roadlab@db:5432/roadlab
      ROADLAB_DATA_DIR: /var/lib/roadlab
    command: ["roadlab", "serve", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - serverdata:/var/lib/roadlab
    depends_on:
      db:
        condition: service_healthy
  worker:
    build: .
    command: ["roadlab", "worker", "--server", "http://server:8000", "--rig", "sim", "--rig-name", "sim-1",
              "--viser-host", "0.0.0.0", "--viser-port", "8080"]
    ports:
      - "127.0.0.1:8080:8080"
    depends_on:
      - server
volumes:
  pgdata:
  serverdata:
