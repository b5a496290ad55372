"""A MuJoCo Warp actor in the cluster (issue 20, part 4), on Warp's CPU device: started like any actor with
``--backend warp``, beside a C-MuJoCo actor of the same run, it streams transitions the learner trains on."""

from tests.integration.cluster_procs import Procs, wait_for


def test_a_warp_actor_beside_a_c_actor_of_the_same_run_streams_acked_rollouts_while_training_goes_on(tmp_path):
    c = Procs(tmp_path)
    try:
        c.learner()
        c.wait_healthy("learner")
        c.replay_server()
        c.wait_healthy("replay")
        c.discriminator()
        c.actor("actor-warp", "--backend", "warp", "--warp-device", "cpu", "--num-envs", "6")
        c.actor("actor-c")
        warp = c.procs["actor-warp"]
        # (a first Warp run on a machine compiles its kernels: about 2 min on this box)
        wait_for(lambda: any(b.get("acked") for a, b in c.store.live_actors().items() if b["backend"] != "mujoco"),
                 400, "the Warp actor's first acked rollout", warp, c.logs / "actor-warp.log")
        n = len(c.rows())
        c.wait_rows(n + 3)
        beats = c.store.live_actors()
        assert sorted((b["backend"], b["num_envs"]) for b in beats.values()) == [("mujoco", 4), ("warp:cpu", 6)]
        assert "6 envs on warp:cpu" in c.log("actor-warp")
        info = c.replay_info()
        assert info.double_consumed_total == 0
        assert all(b["acked"] > 0 for b in beats.values()), beats
    finally:
        c.close()
