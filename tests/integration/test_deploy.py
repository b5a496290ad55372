"""Deployment files against the real tools we have: docker-compose 1.29 (`config -q`) and the
compose services run as local processes; kustomize (kubectl) + kubernetes-validate for the
Kubernetes manifests; and the cross-checks that keep compose, Kubernetes and the CLI in step."""

from __future__ import annotations

import json
import shutil
import subprocess
import uuid

import pytest
import torch

from tests.conftest import REPO
from tests.integration.cluster_procs import REDIS_URL, TINY
from tests.integration.compose_local import COMPOSE, LocalCompose



def need(tool: str, install: str) -> str:
    """The tool's path; a missing tool fails the test (it is an install step, not an option)."""
    exe = shutil.which(tool)
    assert exe, f"{tool} is not on PATH: {install} (.ci/run does this)"
    return exe


def test_compose_file_is_valid_for_a_real_compose_implementation():
    r = subprocess.run([need("docker-compose", "apt-get install docker-compose"), "-f", str(COMPOSE), "config", "-q"],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr


def test_compose_services_run_as_local_processes_train_and_a_restarted_learner_resumes(tmp_path):
    from cluster.store import Store

    run_id = f"test-compose-{uuid.uuid4().hex[:8]}"
    per_iteration = 8 * 32  # TINY: 8 envs x 32 steps
    learner_env = {"AMPRL_SET": " ".join(TINY), "AMPRL_MAX_SAMPLES": str(4 * per_iteration)}
    c = LocalCompose(tmp_path, REDIS_URL, run_id, extra_env={"learner": learner_env})
    assert set(c.services) == {"learner", "replay", "discriminator", "actor"}
    run = tmp_path / "runs" / "compose"
    try:
        c.up()
        learner = c.procs["learner"]
        assert learner.wait(timeout=240) == 0, c.log("learner")[-3000:]  # stops by itself at max samples
        rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
        assert [r["iteration"] for r in rows] == [1, 2, 3, 4]
        # `restart: unless-stopped` + --resume-existing: the same command continues the run (incarnation + 1)
        c.extra_env["learner"] = {**learner_env, "AMPRL_MAX_SAMPLES": str(6 * per_iteration)}
        again = subprocess.run(c.command("learner"), cwd=tmp_path, env=c.env("learner"), capture_output=True,
                               text=True, timeout=240)
        assert again.returncode == 0, again.stdout[-2000:] + again.stderr[-2000:]
    finally:
        c.down()
        Store(REDIS_URL, run_id).clear_run()
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4, 5, 6]
    ckpt = torch.load(run / "checkpoint.pt", weights_only=True)["counters"]
    assert ckpt["incarnation"] == 1 and ckpt["samples"] == 6 * per_iteration
    assert (run / "discriminator.pt").exists()
    history = [json.loads(x) for x in (run / "history.jsonl").read_text().splitlines()]
    assert [h["event"] for h in history][:2] == ["start", "resume"]
    assert "SERVING" not in c.log("actor")  # (the actor has no server; it only streams)
    assert "stopped" in c.log("actor") and "replay stopped" in c.log("replay")


def test_every_compose_env_name_is_an_option_of_the_command_it_configures():
    """An env var the CLI does not read would be silently ignored in a container."""
    from tests.integration.compose_local import resolved

    spec = resolved()
    envvars = cli_envvars()
    for name, s in spec["services"].items():
        if s.get("image") != "amprl:latest":
            continue
        cmd = s["command"][0]
        unknown = {k for k in s["environment"] if k not in envvars[cmd] and k not in GLOBAL_ENV}
        assert not unknown, f"compose service {name}: `amprl {cmd}` reads no {sorted(unknown)}"


# read by the process itself, not by a flag
GLOBAL_ENV = {"AMPRL_TOKEN", "AMPRL_LOG_LEVEL"}


def cli_envvars() -> dict[str, set[str]]:
    """command name → the environment variables its options read (from the real typer/click app)."""
    import typer

    from amprl.cli.main import app

    group = typer.main.get_command(app)
    out = {}
    for name, cmd in group.commands.items():
        out[name] = {e for p in cmd.params for e in ([p.envvar] if isinstance(p.envvar, str) else (p.envvar or []))}
    return out


# ---------------------------------------------------------------------------------------- Kubernetes
K8S = REPO / "deploy" / "k8s"
OVERLAYS = ["cpu", "gpu"]
ROLE_PORTS = {"replay": 50051, "learner": 50052, "discriminator": 50053}


def kustomize(overlay: str) -> list[dict]:
    import yaml

    exe = need("kubectl", "install kubectl with kustomize v5")
    r = subprocess.run([exe, "kustomize", str(K8S / "overlays" / overlay)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return [d for d in yaml.safe_load_all(r.stdout) if d]


def deployments(docs: list[dict]) -> dict[str, dict]:
    return {d["metadata"]["name"]: d for d in docs if d["kind"] == "Deployment"}


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_every_rendered_kubernetes_object_validates_against_the_schemas(overlay):
    import kubernetes_validate

    docs = kustomize(overlay)
    kinds = {d["kind"] for d in docs}
    assert {"Deployment", "Service", "ConfigMap", "PersistentVolumeClaim", "NetworkPolicy",
            "HorizontalPodAutoscaler", "Namespace"} <= kinds
    for d in docs:
        kubernetes_validate.validate(d, "1.37.0", strict=True)
    broken = next(d for d in docs if d["kind"] == "Deployment")  # the validator is not a no-op
    broken = json.loads(json.dumps(broken))
    broken["spec"]["replicas"] = "four"
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(broken, "1.37.0", strict=True)


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_manifests_match_the_compose_file_and_the_cli(overlay):
    """Same image, commands, ports and env names as docker-compose.yml, every env name read by the
    command it configures, probes on the gRPC ports, the token from a Secret, metrics annotated."""
    from tests.integration.compose_local import resolved

    docs = kustomize(overlay)
    deps = deployments(docs)
    envvars = cli_envvars()
    env_cm = next(d for d in docs if d["kind"] == "ConfigMap" and d["metadata"]["name"] == "amprl-env")["data"]
    compose = resolved()["services"]
    assert set(deps) == {"redis", "learner", "replay", "discriminator", "actor"}
    for name in ("learner", "replay", "discriminator", "actor"):
        pod = deps[name]["spec"]["template"]
        c = pod["spec"]["containers"][0]
        cmd = c["args"][0]
        assert cmd == name and cmd in envvars, c["args"]
        env = {**env_cm, **{e["name"]: e.get("value") for e in c.get("env", [])}}
        unknown = {k for k in env if k not in envvars[cmd] and k not in GLOBAL_ENV}
        assert not unknown, f"{name}: `amprl {cmd}` reads no {sorted(unknown)}"
        assert c["image"].split("/")[-1].split(":")[0] == "amprl"
        ann = pod["metadata"]["annotations"]
        assert ann["prometheus.io/scrape"] == "true" and ann["prometheus.io/port"] == env["AMPRL_METRICS_PORT"] == "9100"
        assert pod["spec"]["securityContext"]["runAsNonRoot"] is True
        assert any(v.get("secret", {}).get("secretName") == "amprl-token" for v in pod["spec"]["volumes"])
        assert env["AMPRL_TOKEN_FILE"].startswith(next(m["mountPath"] for m in c["volumeMounts"] if m["name"] == "token"))
        assert c["resources"]["requests"] and c["resources"]["limits"]
        if name in ROLE_PORTS:
            port = ROLE_PORTS[name]
            assert int(env["AMPRL_PORT"]) == port
            assert c["readinessProbe"]["grpc"]["port"] == port and c["livenessProbe"]["grpc"]["port"] == port
            svc = next(d for d in docs if d["kind"] == "Service" and d["metadata"]["name"] == name)
            assert {p["port"] for p in svc["spec"]["ports"]} == {port, 9100}
        # the same command line and environment names as compose
        cs = compose[name]
        assert cs["command"][0] == cmd
        assert [a for a in cs["command"] if a.startswith("--")] == [a for a in c["args"] if a.startswith("--")]
        if name in ROLE_PORTS:
            assert int(cs["environment"]["AMPRL_PORT"]) == int(env["AMPRL_PORT"])
        for k, v in cs["environment"].items():
            if k in GLOBAL_ENV:
                continue
            assert k in env, f"{name}: compose sets {k}, the manifest does not"
            if k not in ("AMPRL_RUN_ID",):  # (the run id names the deployment)
                assert str(env[k]) == str(v), (name, k, env[k], v)
    gpu = {n: deps[n]["spec"]["template"]["spec"]["containers"][0] for n in ("learner", "discriminator")}
    for n, c in gpu.items():
        has_gpu = "nvidia.com/gpu" in c["resources"]["limits"]
        assert has_gpu == (overlay == "gpu"), n
        assert ({e["name"]: e.get("value") for e in c.get("env", [])}.get("AMPRL_DEVICE") == "cuda") == (overlay == "gpu")
    assert "nvidia.com/gpu" not in deps["actor"]["spec"]["template"]["spec"]["containers"][0]["resources"]["limits"]
    # only the roles that need them reach the replay and Redis
    pols = {d["metadata"]["name"]: d for d in docs if d["kind"] == "NetworkPolicy"}
    replay_from = pols["replay-from-roles"]["spec"]["ingress"][0]["from"][0]["podSelector"]["matchExpressions"][0]["values"]
    assert sorted(replay_from) == ["actor", "discriminator", "learner"]
    assert pols["amprl-default-deny-ingress"]["spec"]["policyTypes"] == ["Ingress"]
    assert "ingress" not in pols["amprl-default-deny-ingress"]["spec"]


def test_the_kuberay_job_runs_amprl_sweep_on_the_shipped_sweep_file():
    """RayJob is a CRD (not in the bundled schemas): its shape is checked here; the ConfigMap is
    validated, and the sweep file it carries loads as a valid sweep of valid trial configs."""
    import kubernetes_validate
    import yaml

    from amprl.sweep import load_sweep

    r = subprocess.run([need("kubectl", "install kubectl with kustomize v5"), "kustomize", str(K8S / "ray")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    docs = [d for d in yaml.safe_load_all(r.stdout) if d]
    job = next(d for d in docs if d["kind"] == "RayJob")
    cm = next(d for d in docs if d["kind"] == "ConfigMap")
    kubernetes_validate.validate(cm, "1.37.0", strict=True)
    assert job["apiVersion"] == "ray.io/v1"
    entry = job["spec"]["entrypoint"].split()
    assert entry[:2] == ["amprl", "sweep"] and entry[2] == "/etc/amprl/" + next(iter(cm["data"]))
    assert "sweep" in cli_envvars()  # a real command
    spec = job["spec"]["rayClusterSpec"]
    import ray

    assert spec["rayVersion"] == ray.__version__  # the image's Ray
    pods = [spec["headGroupSpec"]["template"]] + [g["template"] for g in spec["workerGroupSpecs"]]
    for pod in pods:
        c = pod["spec"]["containers"][0]
        assert c["image"].split("/")[-1].split(":")[0] == "amprl" and c["resources"]["limits"]
        assert {m["mountPath"] for m in c["volumeMounts"]} == {"/runs", "/etc/amprl"}
    sweep_file = K8S / "ray" / "sweep.yaml"
    s = load_sweep(sweep_file)
    assert len(s.points()) * s.repeats == 12
