"""gRPC's fork handlers are off in every amprl process (they can hang fork+exec: `cluster up` did)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = "import {module}, os; print(os.environ.get('GRPC_ENABLE_FORK_SUPPORT'))"


def probe(module: str, env: dict[str, str]) -> str:
    r = subprocess.run([sys.executable, "-c", PROBE.format(module=module)], env=env, capture_output=True, text=True,
                       check=True)
    return r.stdout.strip()


@pytest.mark.parametrize("module", ["amprl", "cluster.rpc", "cluster.launcher", "amprl.cli.main"])
def test_grpc_fork_handlers_are_off_before_grpc_is_imported(module):
    env = {k: v for k, v in os.environ.items() if k != "GRPC_ENABLE_FORK_SUPPORT"}
    assert probe(module, env) == "false"


def test_an_explicit_grpc_fork_setting_in_the_environment_wins():
    assert probe("cluster.rpc", {**os.environ, "GRPC_ENABLE_FORK_SUPPORT": "true"}) == "true"


def test_the_launchers_children_inherit_the_setting():
    """The roles `cluster up` starts get the launcher's environment, so they too fork with the handlers off."""
    code = ("import cluster.launcher, subprocess, sys; "
            "print(subprocess.run([sys.executable, '-c', 'import os; print(os.environ[\"GRPC_ENABLE_FORK_SUPPORT\"])'],"
            " capture_output=True, text=True).stdout.strip())")
    env = {k: v for k, v in os.environ.items() if k != "GRPC_ENABLE_FORK_SUPPORT"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "false"
