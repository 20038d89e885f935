# rworld service image. Build from the repository root:
#   docker build -f docker/Dockerfile -t rworld .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app

COPY pyproject.toml README.md ./
COPY rworld ./rworld
COPY api ./api
COPY migrations ./migrations
RUN pip install ".[postgres]" && useradd --create-home rworld && mkdir /data && chown rworld /data

USER rworld
ENV RWORLD_DATABASE_URL=sqlite:////data/rworld.db
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --retries=5 \
  CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health')"
CMD ["rworld", "serve", "--host", "0.0.0.0", "--port", "8000"]
