"""``amprl cluster up --ray ADDRESS``: the same roles, placed on an existing Ray cluster.

Each role process is started by a small Ray actor that Ray places: actors spread over the nodes
(``SPREAD``), the learner and the discriminator where their resources are (one GPU each with
``--device cuda``). The processes are the same ``amprl <role>`` commands as a local cluster, with
the same gRPC and Redis wiring; each binds its node's IP (``--host``), so the addresses work
across nodes. Redis must be reachable from every node (``--redis-url``; without one, a
``redis-server`` is started here, bound to ``cluster.host``, which suits a one-machine Ray).
Logs go to the run folder's ``logs/`` on the node each role runs on.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from amprl.errors import AmprlError


def _runner_class():
    import ray

    @ray.remote(num_cpus=0)
    class RoleRunner:
        """Runs one role's command on this actor's node and reports on it."""

        def __init__(self):
            self.proc: subprocess.Popen | None = None

        def node_ip(self) -> str:
            """The address this node joined the Ray cluster with (``ray start --node-ip-address``)."""
            me = ray.get_runtime_context().get_node_id()
            return next(n["NodeManagerAddress"] for n in ray.nodes() if n["NodeID"] == me)

        def start(self, cmd: list[str], log_path: str, env: dict) -> int:
            os.makedirs(os.path.dirname(log_path), exist_ok=True)
            cmd = [sys.executable, *cmd[1:]]  # this node's Python (same image / environment as the head's)
            from cluster.launcher import die_with_parent

            # the role dies with this actor, and Ray ends the actor when the launcher (its owner) goes
            self.proc = subprocess.Popen(cmd, stdout=open(log_path, "a"), stderr=subprocess.STDOUT,
                                         env={**os.environ, **env}, start_new_session=True, preexec_fn=die_with_parent)
            return self.proc.pid

        def poll(self) -> int | None:
            return self.proc.poll()

        def signal(self, sig: int) -> None:
            if self.proc.poll() is None:
                self.proc.send_signal(sig)

        def wait(self, timeout: float | None) -> int | None:
            try:
                return self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                return None

    return RoleRunner


class RayProcess:
    """A role process on a Ray node, with the ``subprocess.Popen`` methods the launcher uses."""

    def __init__(self, runner, pid: int, node_ip: str):
        self.runner, self.pid, self.node_ip = runner, pid, node_ip
        self.returncode: int | None = None
        self.lost_reason: str | None = None  # set when the process is gone with its Ray actor (no exit code)

    def poll(self) -> int | None:
        import ray

        if self.returncode is None:
            try:
                self.returncode = ray.get(self.runner.poll.remote(), timeout=30)
            except ray.exceptions.GetTimeoutError:
                return None  # the runner is slow to answer: still running as far as anyone knows
            except ray.exceptions.RayActorError as e:  # the node (or the runner) is gone: the process with it
                self.returncode = -9
                self.lost_reason = f"its Ray actor on {self.node_ip} died: {str(e).splitlines()[0]}"
        return self.returncode

    def send_signal(self, sig: int) -> None:
        self.runner.signal.remote(int(sig))

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def wait(self, timeout: float | None = None) -> int:
        import ray

        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired("ray role", timeout)
            ray.get(self.runner.wait.remote(min(left or 5.0, 5.0)), timeout=60)
        return self.returncode


class RaySpawner:
    """Places each role on the Ray cluster at ``address`` (see the module docstring)."""

    def __init__(self, address: str, device: str = "cpu"):
        import ray

        try:
            ray.init(address=address, log_to_driver=False, namespace="amprl")
        except Exception as e:
            raise AmprlError(f"--ray {address}: cannot connect to the Ray cluster ({str(e).splitlines()[0]})") from None
        self.device = device
        self.runner = _runner_class()

    def place(self, role: str):
        """A runner actor for ``role`` (not started yet) and the IP of the node Ray put it on."""
        import ray

        opts: dict = {"num_cpus": 1, "max_restarts": 0}
        if role.startswith("actor"):
            opts["scheduling_strategy"] = "SPREAD"
        elif role in ("learner", "discriminator") and self.device.startswith("cuda"):
            opts["num_gpus"] = 1
        runner = self.runner.options(**opts).remote()
        try:
            ip = ray.get(runner.node_ip.remote(), timeout=120)
        except ray.exceptions.GetTimeoutError:
            raise AmprlError(f"Ray could not place the {role} within 120 s (resources: {opts})") from None
        return runner, ip

    def start(self, runner, ip: str, cmd: list[str], log_path: str, env: dict) -> RayProcess:
        import ray

        return RayProcess(runner, ray.get(runner.start.remote(cmd, log_path, env), timeout=60), ip)

    def close(self) -> None:
        import ray

        ray.shutdown()
