"""Mutation check: do the learning-core tests catch the classic bugs?

Each mutant below is one known bug, written as exact text replacements in one file. For each, a
copy of the working tree gets the bug, the tests that guard it run against the copy, and the mutant
is *killed* when they fail. A surviving mutant means a test that cannot see its bug.

    python bench/mutations.py              # all mutants, a Markdown table; exit 1 if any survives
    python bench/mutations.py --only P1 W2 # some of them
    python bench/mutations.py --check      # only check that every mutant still applies (fast)

The copy lives in a temporary folder; the working tree is never modified.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

DISC = ["tests/unit/test_disc_loss.py", "tests/unit/test_algo.py"]
PPO = ["tests/unit/test_ppo_core.py", "tests/unit/test_algo.py"]
WIRING = ["tests/unit/test_training_wiring.py", "tests/unit/test_algo.py"]
ENV = ["tests/unit/test_env_semantics.py"]
EVAL = ["tests/unit/test_eval_pose_error.py"]
REPLAY = ["tests/unit/test_replay_tables.py", "tests/integration/test_replay_wire.py"]
LAG = ["tests/unit/test_lag_budget.py"]
SCORING = ["tests/integration/test_learner_scoring.py",
           "tests/integration/test_cluster.py::test_one_actor_with_lag_zero_matches_the_embedded_trainer"]


@dataclass(frozen=True)
class Mutant:
    id: str
    bug: str
    file: str
    edits: tuple[tuple[str, str], ...]
    tests: tuple[str, ...]


def m(id, bug, file, edits, tests):
    return Mutant(id, bug, file, tuple(edits), tuple(tests))


MUTANTS = [
    # ------------------------------------------------------------------ replay tables, lag budget, scoring order
    m("R1", "PPO queue hands out the newest segment first (LIFO, not FIFO)", "replay/tables.py",
      [("                s = self.queue.popleft()\n", "                s = self.queue.pop()\n")], REPLAY),
    m("R2", "a resent seq_no is stored a second time", "replay/server.py",
      [("if req.seq_no <= last:", "if req.seq_no < last:")], REPLAY),
    m("R3", "stale segments kept one update past max_policy_lag", "replay/tables.py",
      [("if lag is None or lag > max_lag:", "if lag is None or lag > max_lag + 1:")], REPLAY),
    m("L1", "actor lag budget ignores a learner mid-update", "amprl/algo/lag.py",
      [("len(self.queued) + busy > self.max_lag", "len(self.queued) > self.max_lag")], LAG),
    m("L2", "actor collects max_lag + 2 rollouts per policy version", "amprl/algo/lag.py",
      [("over_budget = self.used > self.max_lag or", "over_budget = self.used > self.max_lag + 1 or")], LAG),
    m("L3", "a 'starving' rollout while the learner updates", "amprl/algo/lag.py",
      [("starving = (not busy and (head is None", "starving = ((head is None")], LAG),
    m("S1", "learner scores a batch with the newest D (one that may have trained on it)", "amprl/algo/agent.py",
      [("return min(newest_round, iteration)", "return newest_round")], SCORING),
    # ------------------------------------------------------------------ discriminator
    m("D1", "gradient penalty without create_graph (never reaches D's weights)", "amprl/algo/amp.py",
      [("create_graph=True", "create_graph=False")], DISC),
    m("D2", "gradient penalty on policy samples instead of reference samples", "amprl/algo/amp.py",
      [("z_pol = disc.amp_norm(pol_amp_obs).detach()", "z_pol = disc.amp_norm(pol_amp_obs).detach().requires_grad_(True)"),
       ("torch.autograd.grad(d_ref.sum(), z_ref,", "torch.autograd.grad(d_pol.sum(), z_pol,")], DISC),
    m("D3", "gradient penalty w.r.t. the raw input, not the normalised one", "amprl/algo/amp.py",
      [("z_ref = disc.amp_norm(ref_amp_obs).detach().requires_grad_(True)",
        "x_ref = ref_amp_obs.detach().clone().requires_grad_(True)\n    z_ref = disc.amp_norm(x_ref)"),
       ("torch.autograd.grad(d_ref.sum(), z_ref,", "torch.autograd.grad(d_ref.sum(), x_ref,")], DISC),
    m("D4", "logit regularisation on the first layer instead of the last", "amprl/algo/amp.py",
      [("logit = (disc.logit_layer.weight**2).sum()", "logit = (disc.net[0].weight**2).sum()")], DISC),
    m("D5", "weight decay includes the biases", "amprl/algo/amp.py",
      [("decay = sum((m.weight**2).sum() for m in disc.net if isinstance(m, torch.nn.Linear))",
        "decay = sum((p**2).sum() for p in disc.net.parameters())")], DISC),
    m("D6", "weight decay on the last layer only", "amprl/algo/amp.py",
      [("decay = sum((m.weight**2).sum() for m in disc.net if isinstance(m, torch.nn.Linear))",
        "decay = (disc.logit_layer.weight**2).sum()")], DISC),
    m("D7", "BCE style reward −log σ(D) (the mirror image) instead of −log(1 − σ(D))", "amprl/algo/amp.py",
      [("r = -torch.log(torch.clamp(1 - prob, min=1e-4))", "r = -torch.log(torch.clamp(prob, min=1e-4))")], DISC),
    m("D8", "LSGAN targets swapped (reference −1, policy +1)", "amprl/algo/amp.py",
      [("return ((d_ref - 1) ** 2).mean(), ((d_pol + 1) ** 2).mean()",
        "return ((d_ref + 1) ** 2).mean(), ((d_pol - 1) ** 2).mean()")], DISC),
    m("D9", "LSGAN style reward not clipped at 0", "amprl/algo/amp.py",
      [("r = torch.clamp(1 - 0.25 * (d - 1) ** 2, min=0.0)", "r = 1 - 0.25 * (d - 1) ** 2")], DISC),
    # ------------------------------------------------------------------ PPO
    m("P1", "surrogate with max instead of min", "amprl/algo/ppo.py",
      [("return -torch.min(ratio * adv,", "return -torch.max(ratio * adv,")], PPO),
    m("P2", "surrogate with the clipped term only", "amprl/algo/ppo.py",
      [("return -torch.min(ratio * adv, torch.clamp(ratio, 1 - clip, 1 + clip) * adv).mean()",
        "return -(torch.clamp(ratio, 1 - clip, 1 + clip) * adv).mean()")], PPO),
    m("P3", "surrogate min(ρ, clip ρ)·A (clip applied before the advantage sign)", "amprl/algo/ppo.py",
      [("return -torch.min(ratio * adv, torch.clamp(ratio, 1 - clip, 1 + clip) * adv).mean()",
        "return -(torch.min(ratio, torch.clamp(ratio, 1 - clip, 1 + clip)) * adv).mean()")], PPO),
    m("P4", "policy loss sign flipped (gradient ascent on the loss)", "amprl/algo/ppo.py",
      [("(policy_loss + cfg.bound_loss_weight * bound_loss).backward()",
        "(-policy_loss + cfg.bound_loss_weight * bound_loss).backward()")], PPO),
    m("P5", "value optimiser never steps", "amprl/algo/ppo.py", [("value_opt.step()", "pass")], PPO),
    m("P6", "Gaussian log-prob averaged over DoFs instead of summed", "amprl/nn/models.py",
      [("- log_std - 0.5 * math.log(2 * math.pi)).sum(-1)", "- log_std - 0.5 * math.log(2 * math.pi)).mean(-1)")],
      PPO + WIRING),
    m("P7", "behaviour log-prob of the mean action, not the sampled one", "amprl/nn/models.py",
      [("return a, gaussian_log_prob(mu, log_std, a)", "return a, gaussian_log_prob(mu, log_std, mu)")], WIRING),
    # ------------------------------------------------------------------ wiring
    m("W1", "w_G / w_S swapped", "amprl/algo/amp.py",
      [("return task_weight * task_rewards + (1.0 - task_weight) * style_rewards",
        "return task_weight * style_rewards + (1.0 - task_weight) * task_rewards")], WIRING),
    m("W2", "truncated steps keep the reset observation as next_obs", "amprl/algo/rollout.py",
      [("pre_reset[ended] = info[\"final_obs\"][ended]", "pass")], WIRING),
    m("W3", "truncated steps treated as terminal (no bootstrap)", "amprl/algo/ppo.py",
      [("compute_gae(rewards, values, next_values, rollout.terminated, rollout.truncated,",
        "compute_gae(rewards, values, next_values, rollout.terminated | rollout.truncated, rollout.truncated,")], WIRING),
    m("W4", "terminated steps bootstrap from the next state", "amprl/algo/gae.py",
      [("deltas = rewards + gamma * not_term * next_values - values", "deltas = rewards + gamma * next_values - values")],
      WIRING),
    m("W5", "V(s_t+1) taken from obs instead of next_obs", "amprl/algo/ppo.py",
      [("next_values = value(flat(rollout.next_obs))", "next_values = value(flat(rollout.obs))")], WIRING),
    m("W6", "observation normaliser updated before the PPO update (ratio ≠ 1 at the start)", "amprl/algo/ppo.py",
      [("    m = ppo_update(policy, value, policy_opt, value_opt, batch, cfg, generator)\n"
        "    policy.obs_norm.update(batch[\"obs\"])",
        "    policy.obs_norm.update(batch[\"obs\"])\n"
        "    m = ppo_update(policy, value, policy_opt, value_opt, batch, cfg, generator)")], WIRING),
    m("W7", "observation normaliser never updated", "amprl/algo/ppo.py",
      [("    policy.obs_norm.update(batch[\"obs\"])  # for the next rollout", "    pass  # for the next rollout")], WIRING),
    m("W8", "AMP normaliser updated after the D step (D sees un-normalised first batches)", "amprl/algo/amp.py",
      [("    disc.amp_norm.update(torch.cat([ref, pol]))  # update first, then normalise (incl. this batch)\n"
        "    k = cfg.batch_size\n"
        "    return update_discriminator(disc, optimizer, ref.split(k), pol.split(k), cfg)",
        "    k = cfg.batch_size\n"
        "    m = update_discriminator(disc, optimizer, ref.split(k), pol.split(k), cfg)\n"
        "    disc.amp_norm.update(torch.cat([ref, pol]))\n"
        "    return m")], WIRING),
    # ------------------------------------------------------------------ env
    m("E1", "grace period one step short (>= instead of >)", "amprl/env/env.py",
      [("(self.episode_step > cfg.termination_grace_steps)", "(self.episode_step >= cfg.termination_grace_steps)")], ENV),
    m("E2", "final_obs aliases the returned observation (reset one written into it)", "amprl/env/env.py",
      [("            final = np.zeros_like(obs)\n            final[done] = obs[done]\n", "            final = obs\n")], ENV),
    m("E3", "env AMP history in reverse order ([Φ(s_t+1), Φ(s_t)])", "amprl/env/env.py",
      [("        self.amp_hist[:, :-1] = self.amp_hist[:, 1:]\n        self.amp_hist[:, -1] = self.amp_features()\n",
        "        self.amp_hist[:, 1:] = self.amp_hist[:, :-1].copy()\n        self.amp_hist[:, 0] = self.amp_features()\n")], ENV),
    m("E4", "library AMP observation in reverse order", "amprl/motion/library.py",
      [("offsets = np.arange(num_steps) * dt", "offsets = np.arange(num_steps)[::-1] * dt")], ENV),
    # ------------------------------------------------------------------ evaluation
    m("V1", "DTW mean divided by the number of simulated frames", "amprl/eval.py",
      [("return float(acc[n, m] / steps[n, m])", "return float(acc[n, m] / n)")], EVAL),
    m("V2", "frame-by-frame mean instead of DTW", "amprl/eval.py",
      [("    n, m = cost.shape\n", "    n, m = cost.shape\n    k = min(n, m)\n    return float(cost[np.arange(k), np.arange(k)].mean())\n")],
      EVAL),
    m("V3", "DTW without horizontal moves", "amprl/eval.py",
      [("a, b, c = acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1]", "a, b, c = acc[i - 1, j - 1], acc[i - 1, j], np.inf")], EVAL),
    m("V4", "pose error not relative to the root", "amprl/eval.py",
      [("return xpos - xpos[:, :1, :]", "return xpos")], EVAL),
]


def apply(text: str, mut: Mutant) -> str:
    for old, new in mut.edits:
        n = text.count(old)
        if n != 1:
            raise SystemExit(f"mutant {mut.id}: expected the text to mutate once in {mut.file}, found it {n} times: {old!r}")
        text = text.replace(old, new)
    return text


def copy_tree(dst: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for f in filter(None, files):
        src = REPO / f
        if src.is_file():
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / f)


def run_tests(root: Path, tests, timeout: float) -> tuple[str, float, str]:
    env = {**os.environ, "PYTHONPATH": str(root), "PYTHONDONTWRITEBYTECODE": "1",
           "AMPRL_FIXTURES": os.environ.get("AMPRL_FIXTURES", str(REPO.parent / "shared" / "fixtures"))}
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests], cwd=root,
                           env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "killed (timeout)", time.perf_counter() - t0, ""
    dt = time.perf_counter() - t0
    failed = [ln.split(" ")[1].split("::")[-1] for ln in r.stdout.splitlines() if ln.startswith("FAILED ")]
    if r.returncode == 0:
        return "survived", dt, ""
    if not failed:
        failed = (r.stdout + r.stderr).strip().splitlines()[-1][:200] if (r.stdout + r.stderr).strip() else ""
    return ("killed" if r.returncode == 1 else f"killed (pytest exit {r.returncode})"), dt, ", ".join(failed)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="*", help="mutant ids to run (default: all)")
    ap.add_argument("--check", action="store_true", help="only check that every mutant applies to the current code")
    ap.add_argument("--json", action="store_true", help="print the results as JSON instead of a Markdown table")
    ap.add_argument("--timeout", type=float, default=600, help="seconds per mutant's test run")
    args = ap.parse_args()
    chosen = [mu for mu in MUTANTS if not args.only or mu.id in args.only]
    for mu in chosen:
        apply((REPO / mu.file).read_text(), mu)
        for t in mu.tests:
            if not (REPO / t.split("::")[0]).is_file():
                raise SystemExit(f"mutant {mu.id}: test file {t} does not exist")
    if args.check:
        print(f"{len(chosen)} mutants apply cleanly")
        return 0
    results = []
    with tempfile.TemporaryDirectory(prefix="amprl-mutants-") as tmp:
        root = Path(tmp)
        copy_tree(root)
        probe = subprocess.run([sys.executable, "-c", "import amprl; print(amprl.__file__)"], cwd=root,
                               env={**os.environ, "PYTHONPATH": str(root)}, capture_output=True, text=True, check=True)
        if not probe.stdout.strip().startswith(str(root)):
            raise SystemExit(f"the copy's amprl is not the one imported ({probe.stdout.strip()})")
        all_tests = sorted({t for mu in chosen for t in mu.tests})
        status, dt, failed = run_tests(root, all_tests, args.timeout)
        if status != "survived":
            raise SystemExit(f"the unmutated code fails its own tests ({failed}); fix that first")
        print(f"baseline: {len(all_tests)} test files pass on the unmutated copy ({dt:.0f} s)", file=sys.stderr)
        for mu in chosen:
            path = root / mu.file
            original = path.read_text()
            path.write_text(apply(original, mu))
            try:
                status, dt, failed = run_tests(root, mu.tests, args.timeout)
            finally:
                path.write_text(original)
            results.append({"id": mu.id, "bug": mu.bug, "file": mu.file, "status": status, "seconds": round(dt, 1),
                            "failed_tests": failed})
            print(f"{mu.id:4s} {status:10s} {dt:5.1f}s  {mu.bug}", file=sys.stderr)
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        print("| mutant | bug | file | result | first failing test |\n|---|---|---|---|---|")
        for r in results:
            print(f"| {r['id']} | {r['bug']} | `{r['file']}` | {r['status']} | {r['failed_tests'] or '—'} |")
    survivors = [r["id"] for r in results if r["status"] == "survived"]
    print(f"{len(results) - len(survivors)}/{len(results)} killed" + (f"; survived: {survivors}" if survivors else ""),
          file=sys.stderr)
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
