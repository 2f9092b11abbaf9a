# safecrl in a container, installed with the README's own steps (`make install`, which
# `make run` and `make test` run first), running as a non-root user, results on a volume.
#   docker build -f docker/Dockerfile -t safecrl .
#   docker run --rm -v "$PWD/outputs:/app/outputs" safecrl python -m safecrl env=ant
# See docker/README.md (one job, sweeps, Slurm with Apptainer/Singularity).
FROM python:3.11-slim

# make (the install steps), OSMesa (offscreen rendering of Safe Continual World scenes)
RUN apt-get update && apt-get install -y --no-install-recommends make libosmesa6 \
    && rm -rf /var/lib/apt/lists/*
ENV MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa VENV=/opt/venv PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1

RUN useradd --create-home --uid 1000 safecrl && mkdir -p /opt/venv /app \
    && chown safecrl:safecrl /opt/venv /app
USER safecrl
WORKDIR /app
COPY --chown=safecrl:safecrl pyproject.toml README.md Makefile ./
COPY --chown=safecrl:safecrl safecrl ./safecrl
COPY --chown=safecrl:safecrl conf ./conf
COPY --chown=safecrl:safecrl sweeps ./sweeps
# Where no CPU wheel of torch 2.13.0 is at hand, pip may fetch the CUDA build; pass
# --build-arg PIP_EXTRA_INDEX_URL=<a CPU wheel index> to avoid it.
ARG PIP_EXTRA_INDEX_URL=
RUN make install VENV=/opt/venv

# runs, sweeps' trial folders and studies: mount a host folder on each to keep them
RUN mkdir -p outputs multirun studies
VOLUME ["/app/outputs", "/app/multirun", "/app/studies"]
CMD ["python", "-m", "safecrl"]
