# dfcn explorer: `panel serve app` on a slim Python base.
#
#   docker build -t dfcn .
#   docker run --rm --init -p 127.0.0.1:5006:5006 dfcn   # then open http://localhost:5006/
#
# Runtime settings (environment variables, read by docker/entrypoint.sh):
#   DFCN_PORT                    port panel listens on inside the container    (default 5006)
#   DFCN_ALLOW_WEBSOCKET_ORIGIN  comma-separated host[:port] list of browser origins allowed to
#                                open the app's websocket (default: localhost:$DFCN_PORT and
#                                127.0.0.1:$DFCN_PORT, i.e. local browsers only)
#   DFCN_ALLOW_HOST              comma-separated host[:port] list the HTTP Host header must match
#                                (default: the websocket origins; blocks DNS rebinding)
#   DFCN_NUM_PROCS               number of server processes; 0 = one per CPU, at most 4 per CPU
#                                (default 1)
#   DFCN_MAX_SESSIONS            open pages per process, then a "server full" page (503);
#                                0 = no limit (default 10)
# Publish the port under the same number (-p 127.0.0.1:5006:5006) or list the address the
# browser uses in DFCN_ALLOW_WEBSOCKET_ORIGIN (and so in the Host allow-list).
# Arguments after the image name are passed on to `panel serve` (e.g. --prefix /dfcn).
#
# BASE must provide python3 (>= 3.11) with the venv module: python:3.12-slim does, and so does
# a Debian bookworm rootfs with python3, python3-venv (the container test builds one).
ARG BASE=python:3.12-slim
FROM ${BASE}

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH

# A virtual environment works on every base (Debian's system pip is "externally managed").
RUN python3 -m venv /opt/venv

# Dependencies first, in their own layer, pinned to the versions the test suite passes with;
# the list comes from pyproject.toml itself, so editing dfcn/ or app/ does not reinstall them.
COPY pyproject.toml docker/constraints.txt /tmp/dfcn-build/
RUN cd /tmp/dfcn-build \
 && python -c "import tomllib; print(*tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies'], sep='\n')" > requirements.txt \
 && pip install -c constraints.txt -r requirements.txt \
 && rm -rf /tmp/dfcn-build

# The package itself (.dockerignore keeps the context to pyproject.toml, README, dfcn/, app/, docker/).
COPY . /tmp/dfcn-src/
RUN pip install -c /tmp/dfcn-src/docker/constraints.txt /tmp/dfcn-src \
 && install -d -m 0755 /srv/dfcn \
 && cp -r /tmp/dfcn-src/app /srv/dfcn/app \
 && install -m 0755 /tmp/dfcn-src/docker/entrypoint.sh /usr/local/bin/dfcn-serve \
 && rm -rf /tmp/dfcn-src \
 && groupadd --gid 10001 dfcn \
 && useradd --uid 10001 --gid 10001 --create-home --home-dir /home/dfcn \
      --shell /usr/sbin/nologin dfcn

# Numeric user so that orchestrators can verify runAsNonRoot.
USER 10001:10001
WORKDIR /srv/dfcn
ENV HOME=/home/dfcn \
    DFCN_PORT=5006 \
    DFCN_NUM_PROCS=1
EXPOSE 5006

# Panel's liveness endpoint (`panel serve --liveness`); the slim base has no curl.
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
  CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/liveness' % os.environ.get('DFCN_PORT', '5006'), timeout=4)"]

ENTRYPOINT ["dfcn-serve"]
CMD []
