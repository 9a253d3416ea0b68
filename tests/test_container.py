"""Build the repository's ``Dockerfile`` with podman for real, run the image and probe it.

No image registry is reachable on the build machines, so the ``python:3.12-slim`` base is
replaced by a Debian bookworm root filesystem with python3 made by ``docker/make_base.sh``
(debootstrap from the Debian mirror; the tarball is cached in the temp directory under a key
of the script's content, so a rerun is fast and a clean machine builds it from scratch).  The
image is then built from the repository itself and run three ways:

* with the defaults: ``/liveness`` answers from the host, Panel's liveness probe renders the
  real app (``/liveness?endpoint=/app``), ``/`` leads to the Bokeh/Panel page, the image's
  HEALTHCHECK passes, the server runs as a non-root user, the websocket accepts only local
  origins and the server only local ``Host`` names (as a browser on the host sends them with
  ``-p 127.0.0.1:5006:5006``), and ``podman stop`` (SIGTERM) stops it in seconds while a slow
  solve is in flight (made slow by a test-only ``sitecustomize`` mounted into the container);
* configured through ``DFCN_PORT``, ``DFCN_NUM_PROCS``, ``DFCN_ALLOW_WEBSOCKET_ORIGIN`` and
  ``DFCN_ALLOW_HOST`` (normalised: ``DFCN_PORT=08080``);
* with an invalid setting, which must stop the container with a message naming the variable.

Containers and images are removed even on failure (the cached base tarball stays).

Podman quirks of these machines, each needed: the ``runc`` runtime (``crun`` fails on hybrid
cgroups), explicit ``--ulimit`` values for ``podman run`` (runc cannot raise the default
RLIMIT_NOFILE here), ``--format docker`` for ``podman build`` (the OCI format drops
HEALTHCHECK; ``--layers=false`` leaves no intermediate images behind), ``--health-interval
disable`` (no systemd for podman's healthcheck timer; the test runs the check itself with
``podman healthcheck run``) and networks that need no iptables (netavark's bridge fails with
"netavark: No such file or directory" where iptables is not installed): ``--network host``
for the build, ``--network slirp4netns`` for the containers.
"""

import asyncio
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path

import pytest

pytestmark = pytest.mark.container

ROOT = Path(__file__).resolve().parents[1]
PODMAN = ["podman", "--runtime", "runc"]
NETWORK = ["--network", "slirp4netns"]
RUN_LIMITS = ["--ulimit", "nofile=20000:20000", "--ulimit", "nproc=4096:4096"]
# Debian packages that provide everything this test runs (podman pulls in conmon and
# containers-common; catatonit backs `podman run --init`).
APT_PACKAGES = ["podman", "runc", "catatonit", "debootstrap", "netavark", "aardvark-dns",
                "fuse-overlayfs", "slirp4netns", "uidmap"]
# Local HTTP only: never route the probes through a proxy from the environment.
HTTP = urllib.request.build_opener(urllib.request.ProxyHandler({}))
TAG = uuid.uuid4().hex[:10]


def _missing_tools():
    return [tool for tool in ("podman", "runc", "debootstrap") if shutil.which(tool) is None]


def _ensure_tools():
    """Install the container tools with apt if they are missing; skip if that is impossible."""
    if os.geteuid() != 0:
        pytest.skip("the container test needs root (debootstrap, chroot, rootful podman)")
    if not _missing_tools():
        return
    if shutil.which("apt-get") is None:
        pytest.skip(f"{', '.join(_missing_tools())} missing and no apt-get to install them")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    for command in (["apt-get", "update"],
                    ["apt-get", "install", "-y", "--no-install-recommends", *APT_PACKAGES]):
        result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)
        if result.returncode != 0:
            pytest.skip(f"could not install {APT_PACKAGES}: {result.stderr[-2000:]}")
    if _missing_tools():
        pytest.skip(f"{', '.join(_missing_tools())} still missing after apt-get install")


def _run(command, *, timeout=120, check=True):
    result = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    if check and result.returncode != 0:
        raise AssertionError(f"{' '.join(command)} exited {result.returncode}:\n"
                             f"{result.stdout[-4000:]}\n{result.stderr[-4000:]}")
    return result


def _podman(*args, **kwargs):
    return _run([*PODMAN, *args], **kwargs)


def _remove_image(name):
    _podman("rmi", "--force", name, check=False)


@pytest.fixture(scope="module")
def image():
    """The image built from the repository's Dockerfile on the local Debian base."""
    _ensure_tools()
    assert (ROOT / "app" / "main.py").is_file(), "app/main.py is missing: nothing to serve"
    base = f"localhost/dfcn-test-base:{TAG}"
    name = f"localhost/dfcn-test:{TAG}"
    cache = Path(tempfile.gettempdir()) / "dfcn-container-cache"
    try:
        _run(["sh", str(ROOT / "docker" / "make_base.sh"), base, str(cache)], timeout=900)
        _podman("build", "--format", "docker", "--layers=false", "--network", "host",
                "--build-arg", f"BASE={base}",
                "--tag", name, "--file", str(ROOT / "Dockerfile"), str(ROOT), timeout=1500)
        yield name
    finally:
        _remove_image(name)
        _remove_image(base)


class Container:
    """A detached container of the image with its port published on 127.0.0.1."""

    def __init__(self):
        self.name = f"dfcn-test-{uuid.uuid4().hex[:10]}"
        self.url = None
        self.host = None

    def start(self, image, port=5006, env=(), host=None, extra=()):
        """Run ``image``; requests send ``Host: host`` (default ``localhost:port``: what a
        browser on the host sends when the port is published as the same number)."""
        env_args = [arg for item in env for arg in ("--env", item)]
        self.host = host or f"localhost:{port}"
        _podman("run", "--detach", "--init", *RUN_LIMITS, *NETWORK, "--health-interval",
                "disable", "--name", self.name, "--publish", f"127.0.0.1::{port}", *extra,
                *env_args, image)
        mapping = _podman("port", self.name, f"{port}/tcp").stdout.split()[0]
        self.url = "http://" + mapping.replace("0.0.0.0", "127.0.0.1")

    def logs(self):
        result = _podman("logs", self.name, check=False)
        return result.stdout + result.stderr

    def exec(self, *command):
        return _podman("exec", self.name, *command).stdout.strip()

    def get(self, path, timeout=10, host=None):
        """(status, final URL, body) of a GET; an HTTP error status is returned, not raised."""
        request = urllib.request.Request(self.url + path, headers={"Host": host or self.host})
        try:
            with HTTP.open(request, timeout=timeout) as response:
                return response.status, response.geturl(), response.read().decode()
        except urllib.error.HTTPError as error:
            return error.code, error.geturl(), error.read().decode(errors="replace")

    def wait_ready(self, timeout=120):
        """Wait until ``/liveness`` answers from the host and the HEALTHCHECK passes."""
        deadline = time.monotonic() + timeout
        while True:
            state = _podman("inspect", "--format", "{{.State.Status}}", self.name).stdout
            assert state.strip() == "running", f"container stopped:\n{self.logs()}"
            try:
                status, _, body = self.get("/liveness", timeout=5)
                if status == 200 and json.loads(body) == {"/liveness": True}:
                    break
            except (OSError, urllib.error.URLError, ValueError):
                pass
            assert time.monotonic() < deadline, f"no /liveness in {timeout} s:\n{self.logs()}"
            time.sleep(1)
        health = _podman("healthcheck", "run", self.name, check=False)
        assert health.returncode == 0, f"HEALTHCHECK failed: {health.stdout}{health.stderr}"

    def remove(self):
        _podman("rm", "--force", "--time", "2", self.name, check=False)


@pytest.fixture
def container_factory(image):
    started = []

    def start(**kwargs):
        started.append(Container())  # registered first: removed even if the start fails
        started[-1].start(image, **kwargs)
        return started[-1]

    yield start
    for container in started:
        container.remove()


def _websocket_status(container, origin, page, host=None):
    """Open the app's Bokeh websocket with an ``Origin`` header: 'open' if the server sends
    its ACK, else the HTTP status of the refused handshake."""
    from tornado.httpclient import HTTPClientError, HTTPRequest
    from tornado.websocket import websocket_connect

    token = re.search(r'"token":\s*"([^"]+)"', page)
    assert token, "no Bokeh session token in the app page"

    async def attempt():
        request = HTTPRequest(container.url.replace("http://", "ws://") + "/app/ws",
                              headers={"Origin": origin, "Host": host or container.host},
                              request_timeout=15)
        try:
            connection = await websocket_connect(request, subprotocols=["bokeh", token[1]])
        except HTTPClientError as error:
            return error.code
        try:
            message = await asyncio.wait_for(connection.read_message(), 15)
        finally:
            connection.close()
        assert message is not None and '"msgtype": "ACK"' in message, message
        return "open"

    return asyncio.run(attempt())


def _panel_processes(container):
    """(pid, uid) of every process in the container running ``panel serve``."""
    script = ("import os\n"
              "for pid in filter(str.isdigit, os.listdir('/proc')):\n"
              "    cmd = open(f'/proc/{pid}/cmdline', 'rb').read().split(b'\\0')\n"
              "    if b'panel' in cmd and b'serve' in cmd:\n"
              "        uid = next(l.split()[1] for l in open(f'/proc/{pid}/status')"
              " if l.startswith('Uid:'))\n"
              "        print(pid, uid)\n")
    out = container.exec("python", "-c", script)
    return [tuple(map(int, line.split())) for line in out.splitlines()]


def test_image_serves_the_app_safely_by_default(container_factory):
    container = container_factory()
    container.wait_ready()

    # Panel renders the real app in the container (500 if app/main.py raises).
    status, _, body = container.get("/liveness?endpoint=/app", timeout=60)
    assert (status, body) == (200, '{"/app": true}'), f"{status} {body}\n{container.logs()}"

    status, final_url, page = container.get("/", timeout=60)
    assert status == 200 and final_url.endswith("/app"), (status, final_url, page[-2000:])
    assert "<html" in page.lower() and "docs_json" in page, "no Bokeh document in the page"
    logs = container.logs()
    assert "Traceback" not in logs and "Error running application" not in logs, logs

    # Non-root: the exec user and the server process itself.
    assert container.exec("id", "-u") != "0"
    processes = _panel_processes(container)
    assert len(processes) == 1 and all(uid != 0 for _, uid in processes), processes

    # Safe default: only localhost origins on the default port may open the websocket.
    assert _websocket_status(container, "http://localhost:5006", page) == "open"
    assert _websocket_status(container, "http://127.0.0.1:5006", page) == "open"
    assert _websocket_status(container, "http://evil.example:5006", page) == 403
    assert _websocket_status(container, "http://localhost:8080", page) == 403
    # ... whatever Sec-Fetch-Site claims, and the Host must be local too (DNS rebinding).
    assert _websocket_status(container, "http://evil.example", page,
                             host="evil.example:5006") == 403
    for host in ("evil.example:5006", "evil.example", "localhost:8080"):
        assert container.get("/app", host=host)[0] == 403, host
    assert container.get("/app", host="127.0.0.1:5006")[0] == 200
    assert "Traceback" not in container.logs()

    # `docker stop` sends SIGTERM: the server (exec'd by the entry point) shuts down cleanly.
    _podman("stop", "--time", "20", container.name, timeout=60)
    code = _podman("inspect", "--format", "{{.State.ExitCode}}", container.name).stdout
    assert code.strip() == "0", container.logs()


SLEEPY_SITE = """
import os, time
def _sleepy(*args, **kwargs):
    open(os.environ["DFCN_TEST_SLOW_MARK"], "a").write(f"{os.getpid()}\\n")
    time.sleep(600)
import sys, dfcn, dfcn.slab  # dfcn.slab is the function; the module is in sys.modules
sys.modules["dfcn.slab"].slab = dfcn.slab = _sleepy
"""


def test_stop_is_quick_with_a_slow_solve_in_flight(container_factory, tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SLEEPY_SITE)
    site.chmod(0o755)
    (site / "sitecustomize.py").chmod(0o644)
    container = container_factory(
        env=["PYTHONPATH=/opt/dfcn-test", "DFCN_TEST_SLOW_MARK=/tmp/slow_mark"],
        extra=["--volume", f"{site}:/opt/dfcn-test:ro"])
    container.wait_ready()
    status, _, page = container.get("/app?orientation=vertical&view=slab&bc0=1e6", timeout=60)
    assert status == 200, (status, page[-2000:], container.logs())
    deadline = time.monotonic() + 60
    while container.exec("sh", "-c", "cat /tmp/slow_mark 2>/dev/null || true") == "":
        assert time.monotonic() < deadline, f"the slow solve never started:\n{container.logs()}"
        time.sleep(1)
    t0 = time.monotonic()
    _podman("stop", "--time", "30", container.name, timeout=60)
    elapsed = time.monotonic() - t0
    code = _podman("inspect", "--format", "{{.State.ExitCode}}", container.name).stdout
    assert code.strip() == "0" and elapsed < 8, (code, elapsed, container.logs())


def test_environment_configures_port_origins_and_processes(container_factory):
    container = container_factory(port=8080, host="dfcn.example.org", env=[
        "DFCN_PORT=08080", "DFCN_NUM_PROCS=2",
        "DFCN_ALLOW_WEBSOCKET_ORIGIN=dfcn.example.org, *.lab.example:443",
        "DFCN_ALLOW_HOST=dfcn.example.org"])
    container.wait_ready()  # the HEALTHCHECK follows DFCN_PORT
    status, _, page = container.get("/app", timeout=60)
    assert status == 200, (status, page[-2000:], container.logs())
    assert container.get("/app", host="localhost:8080")[0] == 403

    processes = _panel_processes(container)  # the parent and its two forked workers
    assert len(processes) == 3 and all(uid != 0 for _, uid in processes), processes

    assert _websocket_status(container, "https://dfcn.example.org", page) == "open"
    assert _websocket_status(container, "https://a.lab.example:443", page) == "open"
    assert _websocket_status(container, "http://localhost:8080", page) == 403


@pytest.mark.parametrize("setting, message", [
    ("DFCN_PORT=http", "DFCN_PORT must be an integer in [1, 65535]"),
    ("DFCN_PORT=70000", "DFCN_PORT must be an integer in [1, 65535]"),
    ("DFCN_NUM_PROCS=-1", "DFCN_NUM_PROCS must be an integer >= 0"),
    ("DFCN_ALLOW_WEBSOCKET_ORIGIN=https://dfcn.example.org", "without scheme"),
    ("DFCN_ALLOW_WEBSOCKET_ORIGIN= , ", "must list at least one host[:port]"),
    ("DFCN_ALLOW_WEBSOCKET_ORIGIN=a b,c", "without scheme, path or spaces"),
    ("DFCN_NUM_PROCS=100000", "DFCN_NUM_PROCS must be an integer >= 0"),
    ("DFCN_ALLOW_HOST=evil example", "DFCN_ALLOW_HOST entries are host[:port]"),
    ("DFCN_MAX_SESSIONS=lots", "DFCN_MAX_SESSIONS must be an integer"),
])
def test_invalid_settings_stop_the_container_with_a_message(image, setting, message):
    result = _podman("run", "--rm", "--init", *RUN_LIMITS, *NETWORK, "--env", setting, image,
                     check=False, timeout=60)
    assert result.returncode == 64, (result.returncode, result.stdout, result.stderr)
    assert setting.split("=")[0] in result.stderr and message in result.stderr, result.stderr
