"""Every plain mistake gets exit code 2 and one line on stderr naming the culprit, never a traceback,
and leaves the files already in the run folder byte-identical. Real subprocesses, run concurrently
(each case is independent), one pytest case per row."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.conftest import REPO
from tests.integration.test_train_cli import SMALL

# (id, argv with {run} / {tmp} placeholders, text stderr must contain)
CASES = [
    ("out-is-a-file", "train --out {tmp}/afile", "is a file"),
    ("out-under-a-file", "train --out {tmp}/afile/sub", "is a file, not a folder"),
    ("out-unwritable", "train --out /proc/amprl-run/x", "/proc"),
    ("set-not-yaml", "train --out {tmp}/n1 --set ppo.hidden=[1,2", "not valid YAML"),
    ("set-no-equals", "train --out {tmp}/n2 --set ppo.hidden", "section.key=value"),
    ("set-unknown-key", "train --out {tmp}/n3 --set ppo.nosuch=1", "ppo.nosuch"),
    ("set-out-of-range", "train --out {tmp}/n4 --set ppo.gamma=2", "ppo.gamma"),
    ("seed-negative", "train --out {tmp}/n5 --seed -3", "--seed"),
    ("seed-not-a-number", "train --out {tmp}/n6 --seed abc", "--seed"),
    ("max-samples-zero", "train --out {tmp}/n7 --max-samples 0", "--max-samples"),
    # the cluster takes the same run flags and refuses them the same way, before it starts anything
    ("cluster-seed-negative", "cluster up --out {tmp}/c1 --seed -3", "--seed"),
    ("cluster-max-samples-zero", "cluster up --out {tmp}/c2 --max-samples 0", "--max-samples"),
    ("cluster-resume-with-seed", "cluster up --resume --out {run} --seed 3", "--resume"),
    ("task-range-min-above-max", "train --out {tmp}/n8 --task heading --set task.speed_min=5 --set task.speed_max=1",
     "speed_min"),
    ("unknown-task", "train --out {tmp}/n9 --task juggle", "task.name"),
    ("missing-clip", "train --out {tmp}/n10 --motion {tmp}/no_such_clip.txt", "no_such_clip"),
    ("config-missing", "train --out {tmp}/n11 --config {tmp}/missing.yaml", "missing.yaml"),
    ("config-not-yaml", "train --out {tmp}/n12 --config {tmp}/bad.yaml", "bad.yaml"),
    ("out-holds-a-run", "train --out {run}", "already holds a run"),
    ("out-holds-a-started-run", "train --out {tmp}/started", "never checkpointed"),
    ("resume-not-a-run", "train --resume {tmp}/nowhere", "not a run folder"),
    ("resume-with-motion", "train --resume {run} --motion builtin:walk", "--resume"),
    ("resume-network-size", "train --resume {run} --set ppo.hidden=[32]", "ppo.hidden"),
    ("resume-disc-size", "train --resume {run} --set amp.hidden=[32]", "amp.hidden"),
    ("resume-env-count", "train --resume {run} --set env.num_envs=4", "env.num_envs"),
    ("resume-observation-layout", "train --resume {run} --set task.name=heading", "task.name"),
    ("resume-clips", "train --resume {run} --set motion.clips=[deepmimic:run]", "motion.clips"),
    ("resume-seed", "train --resume {run} --set train.seed=3", "train.seed"),
    ("resume-no-checkpoint", "train --resume {tmp}/started", "no checkpoint"),
    ("eval-steps-zero", "eval {run} --steps 0", "--steps"),
    ("eval-episodes-zero", "eval {run} --episodes 0", "--episodes"),
    ("eval-horizon-zero", "eval {run} --horizon 0", "--horizon"),
    ("eval-not-a-run", "eval {tmp}/nowhere", "not a run folder"),
    ("render-onto-a-folder", "render {run} -o {tmp}", "is a folder"),
    ("render-existing-file", "render {run} -o {tmp}/exists.mp4", "--force"),
    ("render-wrong-extension", "render {run} -o {tmp}/v.gif", ".gif"),
    ("render-zero-width", "render {run} -o {tmp}/v.mp4 --width 0", "--width"),
    ("plot-unknown-extension", "plot {run} -o {tmp}/curves.xyz", ".xyz"),
    ("plot-no-extension", "plot {run} -o {tmp}/afile2", "no extension"),
    ("plot-no-metrics", "plot {tmp}/started-empty -o {tmp}/c.png", "metrics.jsonl"),
    ("export-existing-file", "export {run} --onnx {tmp}/exists.onnx", "--force"),
    ("export-wrong-extension", "export {run} --onnx {tmp}/p.txt", ".txt"),
    ("unknown-command", "juggle", "juggle"),
    ("unknown-option", "eval {run} --nosuch", "--nosuch"),
    ("motions-missing-file", "motions inspect {tmp}/no_such.txt", "no_such.txt"),
]


def tree_digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def cli_tmp(tmp_path_factory) -> Path:
    """A folder with a trained run (``run``) and the files the cases name."""
    tmp = tmp_path_factory.mktemp("cli-errors")
    run = tmp / "run"
    subprocess.run([sys.executable, "-m", "amprl.cli.main", "train", "--out", str(run), "--max-samples", "512", *SMALL],
                   cwd=REPO, check=True, capture_output=True)
    (tmp / "afile").write_text("not a folder")
    (tmp / "exists.mp4").write_bytes(b"old video")
    (tmp / "exists.onnx").write_bytes(b"old model")
    (tmp / "bad.yaml").write_text("ppo: [unclosed\n")
    started = tmp / "started"  # a run killed before its first checkpoint
    started.mkdir()
    (started / "config.yaml").write_text((run / "config.yaml").read_text())
    (started / "metrics.jsonl").write_text('{"iteration": 1, "samples": 256}\n')
    (tmp / "started-empty").mkdir()
    (tmp / "started-empty" / "config.yaml").write_text((run / "config.yaml").read_text())
    return tmp


@pytest.fixture(scope="module")
def results(cli_tmp):
    tmp, run, started = cli_tmp, cli_tmp / "run", cli_tmp / "started"
    before = {"run": tree_digest(run), "started": tree_digest(started), "tmp": sorted(p.name for p in tmp.iterdir())}

    def call(case):
        argv = [a.format(run=run, tmp=tmp) for a in case[1].split(" ")]
        return subprocess.run([sys.executable, "-m", "amprl.cli.main", *argv], cwd=REPO, capture_output=True, text=True,
                              timeout=300)

    with ThreadPoolExecutor(max_workers=4) as pool:
        out = dict(zip([c[0] for c in CASES], pool.map(call, CASES)))
    after = {"run": tree_digest(run), "started": tree_digest(started), "tmp": sorted(p.name for p in tmp.iterdir())}
    return out, before, after


@pytest.mark.parametrize("case_id,argv,culprit", CASES, ids=[c[0] for c in CASES])
def test_mistake_gives_exit_2_and_one_line_naming_the_culprit(results, case_id, argv, culprit):
    r = results[0][case_id]
    lines = r.stderr.strip().splitlines()
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("error: ") and culprit in lines[0], lines[0]


def test_no_mistake_changed_or_left_a_file(results):
    _, before, after = results
    assert after["run"] == before["run"]  # byte-identical run folder
    assert after["started"] == before["started"]
    assert after["tmp"] == before["tmp"]  # no half-made run folder (n1 … n12) and no output file left behind


def test_a_bug_gives_exit_1_a_traceback_and_a_line_saying_so(tmp_path):
    code = ("import sys, amprl.cli.main as m, amprl.cli.run_tools as rt\n"
            "def boom(*a, **k): raise ZeroDivisionError('injected')\n"
            "import amprl.eval; amprl.eval.evaluate = boom\n"
            f"sys.argv = ['amprl', 'eval', '{tmp_path}']\n"
            "m.main()\n")
    (tmp_path / "config.yaml").write_text("{}")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 1
    assert "Traceback" in r.stderr and "ZeroDivisionError" in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("internal error: this is a bug in amprl")


# mistakes a command can see in its flags or folders are said before it imports torch and MuJoCo (seconds on a
# loaded core): the CLI answers them in about a second
BEFORE_TORCH = ["set-unknown-key", "set-out-of-range", "config-missing", "out-is-a-file", "out-holds-a-run",
                "max-samples-zero", "resume-not-a-run", "cluster-max-samples-zero", "eval-not-a-run",
                "eval-steps-zero", "render-wrong-extension", "export-wrong-extension"]
PROBE = ("import atexit, sys\n"
         "atexit.register(lambda: print('torch imported' if 'torch' in sys.modules else 'torch not imported'))\n"
         "from amprl.cli.main import main\n"
         "main(sys.argv[1:])\n")


@pytest.fixture(scope="module")
def probes(cli_tmp):
    tmp, cases = cli_tmp, {c[0]: c for c in CASES}

    def call(case_id):
        argv = [a.format(run=tmp / "run", tmp=tmp) for a in cases[case_id][1].split(" ")]
        return subprocess.run([sys.executable, "-c", PROBE, *argv], cwd=REPO, capture_output=True, text=True,
                              timeout=120)

    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(zip(BEFORE_TORCH, pool.map(call, BEFORE_TORCH)))


@pytest.mark.parametrize("case_id", BEFORE_TORCH)
def test_mistake_is_said_before_torch_is_imported(probes, case_id):
    r = probes[case_id]
    assert r.returncode == 2 and r.stderr.startswith("error: "), (r.returncode, r.stderr)
    assert r.stdout.strip() == "torch not imported", (r.stdout, r.stderr)
