"""Style termination in the cluster (issue 19, part 2): an actor follows D from Redis and ends the
episodes whose style reward stays below ``amp.style_termination_reward`` — the same rule the embedded
trainer applies (tests/unit/test_curriculum.py) — and counts them on its metrics endpoint."""

import re
import urllib.request

from tests.integration.cluster_procs import Procs, wait_for

# a threshold above any LSGAN style reward (≤ 1): every episode ends after exactly 3 steps
SETS = ["amp.style_termination_reward=1.5", "amp.style_termination_steps=3", "env.early_termination=false"]


def terminations(address: str) -> float:
    with urllib.request.urlopen(f"http://{address}/metrics", timeout=5) as r:
        m = re.search(r"^amprl_style_terminations_total(?:\{[^}]*\})? (\S+)$", r.read().decode(), re.M)
    return float(m.group(1)) if m else 0.0


def test_an_actor_ends_episodes_whose_style_reward_stays_low_and_counts_them(tmp_path):
    c = Procs(tmp_path, sets=SETS)
    try:
        c.learner()
        c.wait_healthy("learner")
        c.replay_server()
        c.wait_healthy("replay")
        c.discriminator()
        c.actor("actor-0", "--metrics-port", "0")
        rows = c.wait_rows(3)
        assert all(r["episode_length"] == 3 for r in rows), [r["episode_length"] for r in rows]
        address = next(iter(c.store.live_actors().values()))["metrics"]
        per_rollout = 4 * 32 // 3  # 4 envs, 32 steps: every env ends an episode every 3 steps
        wait_for(lambda: terminations(address) >= 3 * per_rollout, 60, "the actor's style-termination count")
    finally:
        c.close()
