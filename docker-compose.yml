# PostgreSQL for the console. (No Docker engine runs on the development machines; this is for deployment.)
services:
  db:
    image: postgres:15
    environment:
      POSTGRES_DB: sonospine
      POSTGRES_USER: sonospine
      POSTGRES_PASSWORD: change-me
    ports: ["5432:5432"]
    volumes: ["pgdata:/var/lib/postgresql/data"]
volumes:
  pgdata: {}
