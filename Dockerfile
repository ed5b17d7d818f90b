# corral's image: every corral process of docker-compose.yml runs from it (`corral compose`
# writes the services; corral/commands/compose.py says why each setting). The router is the
# official eclipse/zenoh image, at the ZENOH_VERSION this image pins for its Python package.
FROM python:3.11-slim

ARG ZENOH_VERSION
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /src
COPY pyproject.toml README.md ./
COPY corral corral
# Everything is installed at build time: a container needs no network but the compose one.
RUN test -n "$ZENOH_VERSION" || { echo "build with --build-arg ZENOH_VERSION=<eclipse-zenoh's version>" >&2; exit 1; } \
 && pip install . "eclipse-zenoh==${ZENOH_VERSION}" \
 && useradd --create-home --uid 1000 corral \
 && mkdir /runs && chown corral /runs

USER corral
WORKDIR /home/corral
ENTRYPOINT ["corral"]
CMD ["--help"]
