"""Actors of one run with simulators and settings of their own, as a cluster with a GPU actor runs them:

* a MuJoCo Warp actor (issue 20, part 4; here on Warp's CPU device), started like any actor with
  ``--backend warp``, streams beside a C-MuJoCo actor of the same run while the learner trains; it runs
  the device loop (``--warp-loop device``, what a GPU actor runs by default: the env's whole step on the
  device, one copy of each rollout to the host for the wire);
* style termination (issue 19, part 2) in both (on the device in the Warp actor's loop): each actor follows D from Redis and ends the episodes
  whose style reward stays below ``amp.style_termination_reward`` (the embedded trainer's rule,
  tests/unit/test_curriculum.py), and counts them on its metrics endpoint.
"""

import re
import urllib.request

from tests.integration.cluster_procs import Procs, wait_for

# a threshold above any LSGAN style reward (≤ amp.style_reward_scale, 2): every episode ends after exactly 3 steps
SETS = ["amp.style_termination_reward=2.5", "amp.style_termination_steps=3", "env.early_termination=false"]


def terminations(address: str) -> float:
    with urllib.request.urlopen(f"http://{address}/metrics", timeout=5) as r:
        m = re.search(r"^amprl_style_terminations_total(?:\{[^}]*\})? (\S+)$", r.read().decode(), re.M)
    return float(m.group(1)) if m else 0.0


def test_a_warp_actor_beside_a_c_actor_streams_and_both_end_episodes_by_style_termination(tmp_path):
    c = Procs(tmp_path, sets=SETS)
    try:
        c.servers()
        c.actor("actor-warp", "--backend", "warp", "--warp-device", "cpu", "--warp-loop", "device", "--num-envs", "6",
                "--metrics-port", "0")
        c.actor("actor-c", "--metrics-port", "0")
        warp = c.procs["actor-warp"]
        # (a first Warp run on a machine compiles its kernels: about 2 min on this box)
        wait_for(lambda: any(b.get("acked") for b in c.store.live_actors().values() if b["backend"] != "mujoco"),
                 400, "the Warp actor's first acked rollout", warp, c.logs / "actor-warp.log")
        rows = c.wait_rows(len(c.rows()) + 3)
        beats = c.store.live_actors()
        assert sorted((b["backend"], b["num_envs"]) for b in beats.values()) == [("mujoco", 4), ("warp:cpu", 6)]
        assert "6 envs on warp:cpu, device loop" in c.log("actor-warp")
        assert c.replay_info().double_consumed_total == 0
        assert all(r["episode_length"] == 3 for r in rows), [r["episode_length"] for r in rows]
        for b in beats.values():  # every env ends an episode every 3 steps of each 32-step rollout
            wait_for(lambda: terminations(b["metrics"]) >= b["num_envs"] * (32 // 3), 60,
                     f"the style-termination count of the {b['backend']} actor")
    finally:
        c.close()
