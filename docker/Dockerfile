# safecrl in a container: the same install steps as the README (`make install`).
#   docker build -f docker/Dockerfile -t safecrl .
#   docker run --rm -v "$PWD/outputs:/app/outputs" safecrl python -m safecrl env=ant
FROM python:3.11-slim

RUN apt-get update && apt-get install -y --no-install-recommends make libosmesa6 \
    && rm -rf /var/lib/apt/lists/*
ENV MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa VENV=/opt/venv PATH=/opt/venv/bin:$PATH

WORKDIR /app
COPY pyproject.toml README.md Makefile ./
COPY safecrl ./safecrl
COPY conf ./conf
# Where no CPU wheel of torch 2.13.0 is at hand, pip may fetch the CUDA build; pass
# --build-arg PIP_EXTRA_INDEX_URL=<a CPU wheel index> to avoid it.
ARG PIP_EXTRA_INDEX_URL=
RUN make install VENV=/opt/venv

CMD ["python", "-m", "safecrl"]
