# syntax=docker/dockerfile:1
# One image for every amprl role; the entry point is `amprl`, so a container runs
# `amprl replay | actor | learner | discriminator | train | eval ...`.
#
#   CPU (default):  docker build -f deploy/docker/Dockerfile -t amprl:latest .
#   CUDA learner:   docker build -f deploy/docker/Dockerfile --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 -t amprl:cuda .
#   GPU simulation: add --build-arg AMPRL_EXTRAS=warp (MuJoCo Warp, for env.backend=warp)
#
# No secrets are baked in: the bearer token comes at run time (AMPRL_TOKEN or AMPRL_TOKEN_FILE).
ARG PYTHON_VERSION=3.11

FROM python:${PYTHON_VERSION}-slim-bookworm AS build
# torch is pinned like everywhere else in amprl; the index decides CPU or CUDA wheels
ARG TORCH_VERSION=2.13.0
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
# optional extras of the amprl package: "warp" brings mujoco-warp (env.backend=warp)
ARG AMPRL_EXTRAS=
RUN python -m venv /opt/amprl
ENV PATH=/opt/amprl/bin:$PATH PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN pip install --index-url "${TORCH_INDEX}" "torch==${TORCH_VERSION}"
COPY pyproject.toml README.md /src/
COPY amprl /src/amprl
COPY actor /src/actor
COPY learner /src/learner
COPY discriminator /src/discriminator
COPY replay /src/replay
COPY cluster /src/cluster
RUN pip install "/src${AMPRL_EXTRAS:+[${AMPRL_EXTRAS}]}"

FROM python:${PYTHON_VERSION}-slim-bookworm AS runtime
# EGL + Mesa for `amprl render` (MuJoCo offscreen); nothing else beyond Python
RUN apt-get update \
 && apt-get install -y --no-install-recommends libegl1 libgl1-mesa-dri \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /opt/amprl /opt/amprl
ENV PATH=/opt/amprl/bin:$PATH PYTHONUNBUFFERED=1 MUJOCO_GL=egl
RUN useradd --create-home --uid 10001 amprl && mkdir -p /runs && chown amprl:amprl /runs
USER 10001:10001
WORKDIR /home/amprl
VOLUME ["/runs"]
# gRPC: replay 50051, learner 50052, discriminator 50053; Prometheus metrics 9100
EXPOSE 50051 50052 50053 9100
ENTRYPOINT ["amprl"]
CMD ["--help"]
