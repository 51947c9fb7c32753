"""docker/: what can be checked without a container runtime (docker/smoke.sh builds and runs it).

The Dockerfile and compose.yaml parse; every omnitwin command line they hold parses with
omnitwin's own argument parser; the image runs as a non-root user with ``omnitwin serve`` as
its entry point and a health check on the info queryable that follows the endpoint in its
environment; its dependencies are pinned; and those very commands, run directly here (on
loopback instead of 0.0.0.0), start a twin that the health check calls healthy, and
unhealthy once it is gone, and the compose topology through its router.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests.serving import free_port, start_process
from tests.waiting import wait_for
from twin.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCKER = ROOT / "docker"


def dockerfile() -> list[tuple[str, str]]:
    """The Dockerfile's instructions as (INSTRUCTION, arguments), continuation lines joined."""
    lines, current = [], ""
    for raw in (DOCKER / "Dockerfile").read_text().splitlines():
        line = raw.strip()
        if not current and (not line or line.startswith("#")):
            continue
        if line.endswith("\\"):
            current += line[:-1] + " "
            continue
        current += line
        word, _, rest = current.partition(" ")
        lines.append((word.upper(), rest.strip()))
        current = ""
    assert not current, "a continuation line runs off the end of the Dockerfile"
    return lines


def exec_form(text: str) -> list[str]:
    value = json.loads(text)
    assert isinstance(value, list) and all(isinstance(v, str) for v in value), f"not an exec-form array: {text}"
    return value


def instruction(name: str) -> list[str]:
    return [rest for word, rest in dockerfile() if word == name]


def image_env() -> dict[str, str]:
    """The image's environment (its ENV instructions, ``KEY=VALUE`` form)."""
    env = {}
    for rest in instruction("ENV"):
        for item in shlex.split(rest):
            key, sep, value = item.partition("=")
            assert sep, f"ENV in KEY=VALUE form: {rest}"
            env[key] = value
    return env


def compose() -> dict:
    return yaml.safe_load((DOCKER / "compose.yaml").read_text())


def parses(argv: list[str]) -> object:
    """``argv`` (starting with ``omnitwin``) parsed by omnitwin's parser; SystemExit if it does not."""
    assert argv[0] == "omnitwin", argv
    return build_parser().parse_args(argv[1:])


def test_dockerfile_instructions() -> None:
    words = [word for word, _ in dockerfile()]
    known = {"FROM", "ENV", "RUN", "WORKDIR", "COPY", "USER", "EXPOSE", "HEALTHCHECK", "ENTRYPOINT", "CMD", "ARG",
             "LABEL"}
    assert set(words) <= known, set(words) - known
    # no syntax directive (BuildKit would pull a frontend image: no offline builds); the base is
    # an argument (a stand-in offline) that defaults to Python 3.11 on a named Debian release
    assert not (DOCKER / "Dockerfile").read_text().lower().startswith("# syntax")
    assert words[:2] == ["ARG", "FROM"] and instruction("FROM") == ["${BASE}"]
    assert instruction("ARG")[0] == "BASE=python:3.11-slim-bookworm"
    # the package is installed from the repository's own files
    copies = " ".join(instruction("COPY"))
    assert "pyproject.toml" in copies and "twin" in copies
    assert any("pip install --constraint constraints.txt ." in run for run in instruction("RUN"))
    assert "docker/constraints.txt" in copies
    # non-root from the last USER on, and that user is made in the image
    user = instruction("USER")[-1]
    assert user not in ("root", "0")
    assert any("useradd" in run and user in run for run in instruction("RUN"))
    assert words.index("USER") < words.index("ENTRYPOINT")


def test_entrypoint_is_serve_and_its_commands_parse() -> None:
    entry = exec_form(instruction("ENTRYPOINT")[-1])
    cmd = exec_form(instruction("CMD")[-1])
    assert entry == ["omnitwin", "serve"]
    args = parses(entry + cmd)
    # where it listens is the environment's, so a CMD of the user's keeps it, and so does the check
    assert args.command == "serve" and args.no_viewer and args.listen is None
    assert image_env()["OMNITWIN_LISTEN"] == "tcp/0.0.0.0:7447"
    health = instruction("HEALTHCHECK")[-1]
    options, _, command = health.partition("CMD ")
    assert "--interval=" in options and "--timeout=" in options
    check = parses(exec_form(command))
    assert check.command == "health" and check.connect is None  # connects where OMNITWIN_LISTEN says


def test_dockerignore_keeps_the_context_small() -> None:
    """One .dockerignore, at the root, where every builder reads it (BuildKit would prefer a
    docker/Dockerfile.dockerignore, which the legacy builder, podman and Compose v1 ignore)."""
    assert not (DOCKER / "Dockerfile.dockerignore").exists()
    lines = (ROOT / ".dockerignore").read_text().splitlines()
    patterns = [line.strip() for line in lines if line.strip() and not line.startswith("#")]
    assert patterns[0] == "**", "everything is left out first"
    copied = {word for rest in instruction("COPY") for word in shlex.split(rest)[:-1]}
    assert copied == {"pyproject.toml", "README.md", "docker/constraints.txt", "twin"}
    assert {"!pyproject.toml", "!README.md", "!twin/**", "!docker/constraints.txt"} <= set(patterns)


def test_the_images_dependencies_are_pinned_within_the_projects_ranges() -> None:
    import tomllib

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name
    from packaging.version import Version

    pins = {}
    for line in (DOCKER / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, sep, version = line.strip().partition("==")
            assert sep, f"an exact pin (NAME==VERSION): {line}"
            pins[canonicalize_name(name)] = Version(version)
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for text in project["dependencies"]:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is not pinned in docker/constraints.txt"
        assert req.specifier.contains(pins[name]), f"docker/constraints.txt pins {req.name} {pins[name]}: not {req}"


def omnitwin_lines(script: str) -> list[list[str]]:
    """The omnitwin command lines of a shell script (one command per line)."""
    return [shlex.split(line) for line in script.splitlines() if line.strip().startswith("omnitwin ")]


def test_compose_services_and_their_commands(tmp_path) -> None:
    stack = Stack(tmp_path)
    spec = stack.spec
    services = spec["services"]
    assert set(services) == {"certs", "router", "twin", "bridge"}
    assert set(spec["volumes"]) == {"certs", "router-certs", "twin-certs", "bridge-certs"}
    for name in ("router", "twin"):
        for port in services[name].get("ports", []):
            assert str(port).startswith("127.0.0.1:"), f"{name} publishes {port} beyond this host"
    # certs: the CA and every role once, the router's config, and each service its own files only
    certs = services["certs"]
    assert certs["entrypoint"] == ["sh", "-ec"] and certs["image"] == services["twin"]["image"]
    lines = [parses(stack.map("certs", argv)) for argv in omnitwin_lines(certs["command"][0])]
    assert [(a.command, a.action) for a in lines] == [("secure", "init"), ("secure", "config")]
    assert lines[0].keep and {"router", "twin"} <= set(lines[0].hosts) and lines[0].robots == ["robot0"]
    assert lines[1].role == "router" and lines[1].listen == [f"tls/127.0.0.1:{stack.ports['router']}"]
    copies = {line.split()[-1]: line.split()[1:-1] for line in certs["command"][0].splitlines()
              if line.strip().startswith("cp ")}
    assert all("/certs/ca-key.pem" not in files for files in copies.values()), "the CA's key leaves its volume"
    assert {f.rsplit("/", 1)[1] for f in copies["/secure/bridge/"]} == {
        "ca.pem", "bridge-robot0.pem", "bridge-robot0-key.pem", "observer.pem", "observer-key.pem"}
    router = services["router"]
    assert router["image"].startswith("eclipse/zenoh:")
    assert router["command"][:2] == ["-c", "/certs/router.json5"] and "none" in router["command"]
    (stack.volumes["router-certs"] / "router.json5").write_text("{}")  # what certs writes there
    standin = parses(stack.map("router", ["omnitwin", "router", *router["command"]]))  # zenohd's stand-in takes it
    assert standin.rest_http_port == "none" and standin.config == stack.volumes["router-certs"] / "router.json5"
    assert router["volumes"] == ["router-certs:/certs:ro"]
    twin = services["twin"]
    assert twin["build"] == {"context": "..", "dockerfile": "docker/Dockerfile"}
    assert (DOCKER / ".." / twin["build"]["dockerfile"]).resolve() == (DOCKER / "Dockerfile").resolve()
    entry = exec_form(instruction("ENTRYPOINT")[-1])
    assert "tls/router:7447" in twin["command"] and "/certs" in twin["command"]
    assert twin["environment"] == {"OMNITWIN_LISTEN": "tls/0.0.0.0:7447"}  # its health check follows it
    serve = parses(stack.map("twin", entry + twin["command"]))
    assert serve.secure == stack.volumes["twin-certs"] and serve.robot_ids == ["robot0"]
    assert twin["volumes"] == ["twin-certs:/certs:ro"]
    assert twin["depends_on"]["certs"]["condition"] == "service_completed_successfully"
    bridge = services["bridge"]
    assert bridge["image"] == twin["image"]
    assert {"tls/router:7447", "tls/twin:7447"} <= set(bridge["command"])
    args = parses(stack.map("bridge", bridge["entrypoint"] + bridge["command"]))
    assert args.command == "bridge" and args.robot == "robot0" and args.secure == stack.volumes["bridge-certs"]
    assert bridge["depends_on"]["twin"]["condition"] == "service_healthy"
    for name in ("twin", "bridge"):
        test = services[name]["healthcheck"]["test"]
        assert test[0] == "CMD" and "--secure" in test and parses(stack.map(name, test[1:])).command == "health"


def local(argv: list[str], port: int) -> list[str]:
    """A container's command line for this machine: loopback only, a free port."""
    return [a.replace("0.0.0.0:7447", f"127.0.0.1:{port}").replace("127.0.0.1:7447", f"127.0.0.1:{port}")
            for a in argv]


@pytest.mark.timeout(120)
def test_the_images_commands_run_directly() -> None:
    """The entry point with the image's CMD and environment starts a twin; the image's health
    check, run with the same environment, says healthy (exit 0); once the twin is stopped it
    says unhealthy (exit 1)."""
    entry = exec_form(instruction("ENTRYPOINT")[-1])
    cmd = exec_form(instruction("CMD")[-1])
    check = exec_form(instruction("HEALTHCHECK")[-1].partition("CMD ")[2])
    listen = image_env()["OMNITWIN_LISTEN"]
    assert local([listen], 7447) == ["tcp/127.0.0.1:7447"]  # the image's endpoint, moved to a local port

    def env(port: int) -> dict[str, str]:
        return {"OMNITWIN_LISTEN": local([listen], port)[0]}

    proc, port = start_process(lambda port: (entry + cmd)[1:], env=env)
    try:
        health = [sys.executable, "-m", "twin", *check[1:]]
        tries: list[subprocess.CompletedProcess] = []

        def healthy() -> subprocess.CompletedProcess | None:
            tries.append(subprocess.run(health, capture_output=True, text=True, timeout=30,
                                        env={**os.environ, **env(port)}))
            return tries[-1] if tries[-1].returncode == 0 else None

        result = wait_for(healthy, timeout=60, interval=0.0,  # each try is a process that takes a second
                          what=lambda: f"a healthy check (last: {tries[-1].stdout + tries[-1].stderr!r})")
        assert result.stdout.startswith("healthy: ")
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0
    result = subprocess.run(health, capture_output=True, text=True, timeout=30, env={**os.environ, **env(port)})
    assert result.returncode == 1 and result.stdout.startswith("unhealthy: "), shlex.join(health)


class Stack:
    """docker/compose.yaml's services run directly on this machine: each named volume a folder of
    ``tmp``, each service's mounts mapped onto those folders, every address on loopback (the
    services' port 7447 and the viewer's 8080 each a free port)."""

    def __init__(self, tmp: Path) -> None:
        self.spec = compose()
        self.volumes = {name: tmp / name for name in self.spec["volumes"]}
        for path in self.volumes.values():
            path.mkdir()
        self.ports = {name: free_port() for name in ("router", "twin", "bridge", "viewer")}

    def mounts(self, service: str) -> dict[str, Path]:
        """Where ``service``'s mount points are here (the certs service also sees the others')."""
        found = {}
        for volume in self.spec["services"][service].get("volumes", []):
            name, mount = volume.split(":")[:2]
            found[mount] = self.volumes[name]
        return found

    def env(self, service: str) -> dict[str, str]:
        """The environment ``service`` runs in, its values mapped here, over this process's."""
        own = self.spec["services"][service].get("environment", {})
        return {**os.environ, **{key: self.map(service, [str(value)])[0] for key, value in own.items()}}

    def argv(self, service: str, argv: list[str]) -> list[str]:
        """``argv`` as ``service`` runs it, mapped here (omnitwin run by this Python)."""
        out = self.map(service, argv)
        return [sys.executable, "-m", "twin", *out[1:]] if out[0] == "omnitwin" else out

    def map(self, service: str, argv: list[str]) -> list[str]:
        own = self.ports["router" if service == "certs" else service]  # certs writes the router's listen
        mounts = sorted(self.mounts(service).items(), key=lambda m: -len(m[0]))  # /secure/twin before /secure

        def one(arg: str) -> str:
            arg = re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", arg)  # compose's ${VAR:-default}, unset here
            arg = arg.replace("router:7447", f"127.0.0.1:{self.ports['router']}")
            arg = arg.replace("twin:7447", f"127.0.0.1:{self.ports['twin']}")
            arg = arg.replace("0.0.0.0:7447", f"127.0.0.1:{own}").replace("127.0.0.1:7447", f"127.0.0.1:{own}")
            if arg == "0.0.0.0":
                return "127.0.0.1"
            if arg == "8080":
                return str(self.ports["viewer"])
            for mount, path in mounts:
                if arg == mount or arg.startswith(mount + "/"):
                    return str(path) + arg[len(mount):]
            return arg

        return [one(a) for a in argv]


def healthy_within(argv: list[str], timeout: float = 60, env: dict[str, str] | None = None) -> str:
    tries: list[subprocess.CompletedProcess] = []

    def healthy() -> subprocess.CompletedProcess | None:
        tries.append(subprocess.run(argv, capture_output=True, text=True, timeout=30, env=env))
        return tries[-1] if tries[-1].returncode == 0 else None

    result = wait_for(healthy, timeout=timeout, interval=0.0,  # each try is a process that takes a second
                      what=lambda: f"{shlex.join(argv)} healthy (last: {tries[-1].stdout + tries[-1].stderr!r})")
    return result.stdout


@pytest.mark.timeout(180)
def test_the_secure_compose_stack_runs_directly(tmp_path) -> None:
    """The certs service's script makes the certificates, the router's config and each service's
    own folder; the router's command runs that config from the router's folder (``omnitwin
    router``, the stand-in for zenohd); the twin and the bridge start with their commands,
    environments and folders; both health checks say healthy; and a program on the host joins
    through the router with a role's certificate (as the file's header says), while a session
    without one is not let in."""
    stack = Stack(tmp_path)
    services = stack.spec["services"]
    script = "\n".join(shlex.join(stack.argv("certs", shlex.split(line)))
                       for line in services["certs"]["command"][0].splitlines() if line.strip())
    done = subprocess.run(["sh", "-ec", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    again = subprocess.run(["sh", "-ec", script], capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and "kept " in again.stdout, again.stdout + again.stderr  # restarts keep the CA
    router_dir = stack.volumes["router-certs"]
    assert sorted(p.name for p in router_dir.iterdir()) == ["ca.pem", "router-key.pem", "router.json5", "router.pem"]
    config = json.loads((router_dir / "router.json5").read_text())
    tls = config["transport"]["link"]["tls"]
    for field in ("root_ca_certificate", "listen_certificate", "listen_private_key"):  # the router's own mount
        tls[field] = str(stack.mounts("router")["/certs"] / Path(tls[field]).name)
    assert config["listen"]["endpoints"] == [f"tls/127.0.0.1:{stack.ports['router']}"]
    (router_dir / "router.json5").write_text(json.dumps(config))
    processes: list[subprocess.Popen] = []
    names = ["router", "twin", "bridge"]
    try:
        processes.append(subprocess.Popen(stack.argv("router", ["omnitwin", "router", *services["router"]["command"]]),
                                          text=True, stdout=(tmp_path / "router.log").open("w"),
                                          stderr=subprocess.STDOUT))
        wait_for(lambda: "routing on" in (tmp_path / "router.log").read_text() or processes[0].poll() is not None,
                 timeout=60, what="the router up")
        assert processes[0].poll() is None, (tmp_path / "router.log").read_text()
        entry = exec_form(instruction("ENTRYPOINT")[-1])
        processes.append(subprocess.Popen(stack.argv("twin", entry + services["twin"]["command"]), text=True,
                                          env=stack.env("twin"), stdout=(tmp_path / "twin.log").open("w"),
                                          stderr=subprocess.STDOUT))
        print(healthy_within(stack.argv("twin", services["twin"]["healthcheck"]["test"][1:]), env=stack.env("twin")))
        bridge = services["bridge"]
        processes.append(subprocess.Popen(stack.argv("bridge", bridge["entrypoint"] + bridge["command"]), text=True,
                                          stdout=(tmp_path / "bridge.log").open("w"), stderr=subprocess.STDOUT))
        print(healthy_within(stack.argv("bridge", bridge["healthcheck"]["test"][1:])))
        through = f"tls/127.0.0.1:{stack.ports['router']}"
        ls = subprocess.run([sys.executable, "-m", "twin", "ls", "--connect", through,
                             "--secure", str(stack.volumes["certs"])], capture_output=True, text=True, timeout=30)
        assert ls.returncode == 0 and "robot0" in ls.stdout, ls.stdout + ls.stderr
        plain = subprocess.run([sys.executable, "-m", "twin", "ls", "--timeout", "1",
                                "--connect", f"tcp/127.0.0.1:{stack.ports['router']}"],
                               capture_output=True, text=True, timeout=30)
        assert plain.returncode != 0 and "robot0" not in plain.stdout, plain.stdout
    finally:
        for proc in reversed(processes):
            proc.send_signal(signal.SIGTERM)
        codes = [proc.wait(15) for proc in processes]
    assert codes == [0] * len(names), [(tmp_path / f"{n}.log").read_text() for n in names]
