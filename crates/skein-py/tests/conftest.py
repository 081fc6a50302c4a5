"""Shared fixtures: the `skein` command the Python results are held to."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def skein_bin():
    """The `skein` binary: $SKEIN_BIN, else target/debug/skein built by cargo."""
    explicit = os.environ.get("SKEIN_BIN")
    if explicit:
        return explicit
    if shutil.which("cargo") is None:
        pytest.skip("no cargo to build the skein command")
    subprocess.run(["cargo", "build", "-p", "skein-cli", "--bin", "skein", "--locked"], cwd=REPO, check=True)
    return str(REPO / "target" / "debug" / "skein")


@pytest.fixture
def skein(skein_bin):
    """Runs `skein ARGS...`; returns the completed process (checked)."""

    def run(*args, check=True):
        p = subprocess.run([skein_bin, *map(str, args)], capture_output=True, text=True)
        if check and p.returncode != 0:
            raise AssertionError(f"skein {' '.join(map(str, args))} failed ({p.returncode}):\n{p.stderr}")
        return p

    return run


@pytest.fixture
def ctrl_c():
    """Python's own SIGINT handler (KeyboardInterrupt) for the test: a process
    started in the background by a non-interactive shell inherits SIGINT
    ignored, and Python then installs no handler of its own."""
    import signal

    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)
