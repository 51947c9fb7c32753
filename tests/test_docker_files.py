"""docker/: what can be checked without Docker (which cannot run on this machine).

The Dockerfile and compose.yaml parse; every omnitwin command line they hold parses with
omnitwin's own argument parser; the image runs as a non-root user with ``omnitwin serve`` as
its entry point and a health check on the info queryable; and those very commands, run
directly here (on loopback instead of 0.0.0.0), start a twin that the health check calls
healthy, and unhealthy once it is gone.
"""

from __future__ import annotations

import json
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests.serving import start_process
from tests.waiting import wait_for
from twin.cli import build_parser

DOCKER = Path(__file__).resolve().parents[1] / "docker"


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
    assert words[0] == "FROM" and instruction("FROM")[0].startswith("python:3.11")
    # the package is installed from the repository's own files
    copies = " ".join(instruction("COPY"))
    assert "pyproject.toml" in copies and "twin" in copies
    assert any("pip install ." in run for run in instruction("RUN"))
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
    assert args.command == "serve" and args.no_viewer and args.listen == ["tcp/0.0.0.0:7447"]
    health = instruction("HEALTHCHECK")[-1]
    options, _, command = health.partition("CMD ")
    assert "--interval=" in options and "--timeout=" in options
    check = exec_form(command)
    assert parses(check).command == "health"
    assert "tcp/127.0.0.1:7447" in check


def test_dockerignore_keeps_the_context_small() -> None:
    lines = (DOCKER / "Dockerfile.dockerignore").read_text().splitlines()
    patterns = [line.strip() for line in lines if line.strip() and not line.startswith("#")]
    assert patterns[0] == "**", "everything is left out first"
    assert {"!pyproject.toml", "!README.md", "!twin/**"} <= set(patterns)


def test_compose_services_and_their_commands() -> None:
    spec = compose()
    services = spec["services"]
    assert set(services) == {"router", "twin", "bridge"}
    router = services["router"]
    assert router["image"].startswith("eclipse/zenoh:")
    assert "--no-multicast-scouting" in router["command"] and "tcp/0.0.0.0:7447" in router["command"]
    for name in ("router", "twin"):
        for port in services[name].get("ports", []):
            assert str(port).startswith("127.0.0.1:"), f"{name} publishes {port} beyond this host"
    twin = services["twin"]
    assert twin["build"] == {"context": "..", "dockerfile": "docker/Dockerfile"}
    assert (DOCKER / ".." / twin["build"]["dockerfile"]).resolve() == (DOCKER / "Dockerfile").resolve()
    entry = exec_form(instruction("ENTRYPOINT")[-1])
    serve = parses(entry + twin["command"])
    assert "tcp/router:7447" in serve.connect and serve.robot_ids == ["robot0"]
    bridge = services["bridge"]
    assert bridge["image"] == twin["image"]
    args = parses(bridge["entrypoint"] + bridge["command"])
    assert args.command == "bridge" and args.robot == "robot0" and "tcp/router:7447" in args.connect
    assert bridge["depends_on"]["twin"]["condition"] == "service_healthy"
    test = bridge["healthcheck"]["test"]
    assert test[0] == "CMD" and parses(test[1:]).command == "health"




def local(argv: list[str], port: int) -> list[str]:
    """A container's command line for this machine: loopback only, a free port."""
    return [a.replace("0.0.0.0:7447", f"127.0.0.1:{port}").replace("127.0.0.1:7447", f"127.0.0.1:{port}")
            for a in argv]


@pytest.mark.timeout(120)
def test_the_images_commands_run_directly() -> None:
    """The entry point with the image's CMD starts a twin; the image's health check, run the
    same way, says healthy (exit 0); once the twin is stopped it says unhealthy (exit 1)."""
    entry = exec_form(instruction("ENTRYPOINT")[-1])
    cmd = exec_form(instruction("CMD")[-1])
    check = exec_form(instruction("HEALTHCHECK")[-1].partition("CMD ")[2])
    assert "tcp/127.0.0.1:7447" in local(entry + cmd, 7447)  # the image's command, moved to a local port
    proc, port = start_process(lambda port: local(entry + cmd, port)[1:])
    try:
        health = [sys.executable, "-m", "twin", *local(check, port)[1:]]
        tries: list[subprocess.CompletedProcess] = []

        def healthy() -> subprocess.CompletedProcess | None:
            tries.append(subprocess.run(health, capture_output=True, text=True, timeout=30))
            return tries[-1] if tries[-1].returncode == 0 else None

        result = wait_for(healthy, timeout=60, interval=0.0,  # each try is a process that takes a second
                          what=lambda: f"a healthy check (last: {tries[-1].stdout + tries[-1].stderr!r})")
        assert result.stdout.startswith("healthy: ")
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0
    result = subprocess.run(health, capture_output=True, text=True, timeout=30)
    assert result.returncode == 1 and result.stdout.startswith("unhealthy: "), shlex.join(health)
