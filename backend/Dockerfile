# The SonoSpine console (API + console pages + control workers) for docker-compose.yml.
# Build from the repository root:  docker compose build
FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
# dicom3tools: dciodvfy for validating DICOM exports; libgl/libegl: PyBullet's and matplotlib's rendering.
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends dicom3tools libgl1 libegl1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY backend backend
COPY controller controller
COPY models models
COPY frontend frontend
COPY cli cli
COPY migrations migrations
# torch from the CPU index: the default index would pull the CUDA build (gigabytes, unused here).
RUN pip install --extra-index-url https://download.pytorch.org/whl/cpu .

RUN useradd --create-home --uid 10001 sonospine && mkdir -p /data && chown sonospine /data
USER sonospine
ENV SONOSPINE_DATA_DIR=/data
EXPOSE 8000
CMD ["sonospine", "serve", "--host", "0.0.0.0", "--no-migrate"]
