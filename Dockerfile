# The one image rigor's deployments run in (docs/deployment.md). CPU by default:
#   docker build -t rigor:cpu .
#   docker build -t rigor:gpu --build-arg TORCH_VARIANT=cu128 .    # CUDA 12.8 torch wheels
# It installs the project like scripts/setup-env.sh: libusb for open3d, the pinned packages with the
# [da3] extra (and [s3]: s3fs for an s3:// artifact store), then depth-anything-3 alone with --no-deps. No weights
# inside: mount them (e.g. /weights).
FROM python:3.11-slim

ARG TORCH_VARIANT=cpu
ARG TORCH_INDEX=https://download.pytorch.org/whl/${TORCH_VARIANT}

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    DO_NOT_TRACK=1 \
    PREFECT_SERVER_ANALYTICS_ENABLED=false \
    PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS=90 \
    PREFECT_LOGGING_EXTRA_LOGGERS=rigor \
    PREFECT_HOME=/home/rigor/.prefect \
    MPLBACKEND=Agg \
    RIGOR_SRC=/opt/rigor

# libusb-1.0-0: open3d fails to import without it; GL/EGL/X11 client libraries and OpenMP are linked by
# open3d and torch (present on full Debian images, missing from -slim).
RUN apt-get update \
 && apt-get install -y --no-install-recommends libusb-1.0-0 libgl1 libegl1 libx11-6 libgomp1 \
 && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 1000 --shell /usr/sbin/nologin rigor \
 && mkdir -p /data /opt/rigor && chown rigor:rigor /data /opt/rigor

WORKDIR /opt/rigor

# torch first, from the index of the chosen variant, so the project install finds it satisfied
# (pyproject pins torch==2.14.1 / torchvision==0.29.1; "+cpu"/"+cu128" local versions match the pins).
RUN pip install --index-url "${TORCH_INDEX}" --extra-index-url https://pypi.org/simple \
        torch==2.14.1 torchvision==0.29.1

COPY --chown=rigor:rigor pyproject.toml README.md ./
COPY --chown=rigor:rigor rigor ./rigor
COPY --chown=rigor:rigor flows ./flows
COPY --chown=rigor:rigor deploy ./deploy
COPY --chown=rigor:rigor scripts ./scripts
RUN pip install ".[da3,s3]" \
 && pip install --no-deps depth-anything-3==0.1.1 \
 && python -c "import open3d, rigor, flows.settings; print('rigor image ok')"

USER rigor
VOLUME ["/data"]
# Workers: `prefect worker start --pool rigor-cpu|rigor-gpu` (deploy/compose.yaml); one-off: `rigor ...`.
CMD ["rigor", "--help"]
