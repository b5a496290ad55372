"""The compact segment encoding (each state once) and the replay's split of an InsertRequest into the
segments' received bytes: lossless, smaller, and strict about what it accepts."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from amprl.builder import ModelDims
from amprl.v1 import amprl_pb2 as pb
from cluster.wire import (INSERT_SEGMENTS_FIELD, SegmentData, WireError, rollout_segments, segment_from_proto,
                          segment_to_proto, split_insert)

EP = {k: np.zeros(0) for k in ("length", "task_return", "normalized_task_return", "terminated")}


def synthetic(T=12, obs_dim=5, D=3, K=3, resets=(4, 9), seed=0) -> SegmentData:
    """A segment as an env makes one: obs[t] = next_obs[t-1] and each AMP row the previous one shifted by a
    frame, except after the resets (new states, a new AMP window)."""
    rng = np.random.default_rng(seed)
    states = rng.standard_normal((T + 1, obs_dim)).astype(np.float32)
    obs, nxt = states[:-1].copy(), states[1:].copy()
    frames = rng.standard_normal((T + K, D)).astype(np.float32)
    amp = np.stack([frames[t:t + K].reshape(-1) for t in range(T)])
    for r in resets:  # after a reset: obs is the reset state, the AMP window starts afresh
        obs[r] = rng.standard_normal(obs_dim)
        amp[r:] = np.stack([np.concatenate([rng.standard_normal((K - 1) * D), amp[t, -D:]]) if t == r else amp[t]
                            for t in range(r, T)])
        for t in range(r + 1, T):
            amp[t, :-D] = amp[t - 1, D:]
    done = np.zeros(T, bool)
    done[[r - 1 for r in resets]] = True
    return SegmentData(obs=obs, next_obs=nxt, actions=rng.standard_normal((T, 2)).astype(np.float32),
                       log_probs=np.zeros(T, np.float32), task_rewards=np.zeros(T, np.float32), amp_obs=amp,
                       terminated=done, truncated=np.zeros(T, bool), policy_version=(0, 1), actor_id="a", env_index=0,
                       episodes={"length": np.full(len(resets), 5, np.int64), **{k: np.zeros(len(resets), dtype)
                                 for k, dtype in (("task_return", np.float32), ("normalized_task_return", np.float32),
                                                  ("terminated", bool))}})


def test_a_compact_segment_with_resets_decodes_to_exactly_the_full_one():
    s = synthetic()
    dims = ModelDims(obs_dim=5, action_dim=2, amp_obs_dim=9)
    m = segment_to_proto(s, frame_dim=3)
    assert not m.HasField("obs") and not m.HasField("amp_obs")
    assert np.frombuffer(m.obs_restart_steps.data, np.int32).tolist() == [0, 4, 9]
    assert np.frombuffer(m.amp_restart_steps.data, np.int32).tolist() == [0, 4, 9]
    back = segment_from_proto(m, dims, 12)
    for k in ("obs", "next_obs", "amp_obs", "actions", "terminated"):
        assert np.array_equal(getattr(back, k), getattr(s, k)), k
    full = segment_to_proto(s)
    assert full.HasField("obs") and np.array_equal(segment_from_proto(full, dims, 12).amp_obs, s.amp_obs)


def test_a_real_rollout_round_trips_and_compact_is_at_most_1_5_kb_per_transition():
    from amprl.algo.rollout import collect_rollout
    from amprl.builder import build_env, build_models, model_dims
    from amprl.config import Config

    cfg = Config.load(None, ["env.num_envs=4", "ppo.hidden=[32]", "amp.hidden=[32]"])  # the default episodes
    env = build_env(cfg)
    dims = model_dims(cfg, env.character)
    torch.manual_seed(0)
    policy, _, _ = build_models(cfg, dims, env.motion_lib)
    obs, _ = env.reset(seed=0)
    ro, _ = collect_rollout(env, policy, obs, 64, torch.Generator().manual_seed(1), (0, 0))
    assert int(ro.truncated.sum() + ro.terminated.sum()) >= 4  # resets inside the segments (the untrained policy falls)
    frame = dims.amp_obs_dim // cfg.env.num_amp_obs_steps
    full = compact = 0
    for s in rollout_segments(ro, "actor"):
        f, c = segment_to_proto(s), segment_to_proto(s, frame)
        full, compact = full + f.ByteSize(), compact + c.ByteSize()
        back = segment_from_proto(pb.Segment.FromString(c.SerializeToString()), dims, 64)
        for k in ("obs", "next_obs", "amp_obs"):
            assert np.array_equal(getattr(back, k), getattr(s, k)), k
    assert compact / ro.num_samples <= 1500 and compact < 0.6 * full, (compact / ro.num_samples, full / ro.num_samples)


@pytest.mark.parametrize("break_it, why", [
    (lambda m: m.obs_restart_steps.CopyFrom(pb.Tensor(dtype="int32", shape=[3], data=np.int32([1, 4, 9]).tobytes())),
     "must start at 0"),
    (lambda m: m.amp_restart_steps.CopyFrom(pb.Tensor(dtype="int32", shape=[3], data=np.int32([0, 9, 4]).tobytes())),
     "must start at 0, increase"),
    (lambda m: m.obs.CopyFrom(m.next_obs), "not both"),
    (lambda m: m.amp_frames.CopyFrom(pb.Tensor(dtype="float32", shape=[12, 2], data=bytes(12 * 2 * 4))), "divide"),
    (lambda m: m.amp_frames.CopyFrom(pb.Tensor(dtype="float32", shape=[12, 3], data=bytes(12 * 3 * 4))), "newest frame"),
])
def test_a_malformed_compact_segment_is_refused_with_its_reason(break_it, why):
    m = segment_to_proto(synthetic(), frame_dim=3)
    break_it(m)
    with pytest.raises(WireError, match=why):
        segment_from_proto(m, ModelDims(obs_dim=5, action_dim=2, amp_obs_dim=9), 12)


def test_split_insert_hands_back_each_segment_s_bytes_as_sent_and_the_other_fields():
    assert pb.InsertRequest.DESCRIPTOR.fields_by_name["segments"].number == INSERT_SEGMENTS_FIELD
    segs = [segment_to_proto(synthetic(seed=i), frame_dim=3) for i in range(3)]
    req = pb.InsertRequest(actor_id="actor-7", seq_no=12345678901, segments=segs, flush=True)
    header, raw = split_insert(req.SerializeToString())
    assert (header.actor_id, header.seq_no, header.flush, len(header.segments)) == ("actor-7", 12345678901, True, 0)
    assert raw == [s.SerializeToString() for s in segs]
    wire = req.SerializeToString()
    for cut in (len(wire) - 1, 3):
        with pytest.raises(WireError):
            split_insert(wire[:cut])
