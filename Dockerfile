# One image for every MyoReach service; docker-compose.yml picks the command per service.
FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    MYOREACH_DATA_DIR=/data \
    MPLBACKEND=Agg

# Runtime libraries of MuJoCo's and Pinocchio's wheels.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 libgomp1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml README.md ./
COPY backend ./backend
COPY sim_server ./sim_server
COPY models ./models
COPY frontend ./frontend
COPY migrations ./migrations

# torch first and by exact pin. Point PIP_EXTRA_INDEX_URL at a CPU-only wheel index at build
# time (docker compose build --build-arg PIP_EXTRA_INDEX_URL=...) to avoid the CUDA build.
ARG PIP_EXTRA_INDEX_URL=""
RUN pip install --no-cache-dir "torch==2.13.0" \
 && pip install --no-cache-dir -e .

VOLUME ["/data"]
ENTRYPOINT ["myoreach"]
CMD ["--help"]
