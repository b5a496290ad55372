"""The replay tables' guarantees: FIFO and each segment once, blocking inserts, stale drops, the
sample-to-insert rate limiter, and the Tensor codec's validation."""

import threading
import time

import numpy as np
import pytest

from amprl.builder import ModelDims
from amprl.v1 import amprl_pb2 as pb
from cluster.wire import (SegmentData, WireError, sample_ppo_response_bytes, segment_from_proto, segment_to_proto,
                          tensor_from_proto, tensor_to_proto, tensor_view)
from amprl.algo.amp import PolicyFeatureReplay
from replay.tables import QueuedSegment, ReplayTables, policy_lag

DIMS = ModelDims(obs_dim=3, action_dim=2, amp_obs_dim=4)
T = 4


def seg(actor="a", version=(0, 0), env_index=0, fill=0.0) -> SegmentData:
    z = lambda *s: np.full((T, *s), fill, dtype=np.float32)  # noqa: E731
    return SegmentData(obs=z(3), next_obs=z(3), actions=z(2), log_probs=z(), task_rewards=z(), amp_obs=z(4),
                       terminated=np.zeros(T, bool), truncated=np.zeros(T, bool), policy_version=version,
                       actor_id=actor, env_index=env_index,
                       episodes={k: np.zeros(0) for k in ("length", "task_return", "normalized_task_return", "terminated")})


def put(t: ReplayTables, segs: list[SegmentData], seq_no: int, timeout=None) -> bool:
    """Insert as the replay service does: each segment's wire bytes, the message's AMP features."""
    queued = [QueuedSegment(segment_to_proto(s).SerializeToString(), s.steps, s.policy_version, s.actor_id, s.env_index)
              for s in segs]
    return t.insert(queued, np.concatenate([s.amp_obs for s in segs]), seq_no, timeout=timeout)


def tables(capacity=16, spi=0.0, round_size=8, behind=2) -> ReplayTables:
    return ReplayTables(capacity, PolicyFeatureReplay(100, 4, 0.5), spi, round_size, behind)


def test_policy_lag_counts_updates_and_flags_lost_or_future_policies():
    assert policy_lag((0, 3), (0, 5)) == 2
    assert policy_lag((0, 5), (1, 5)) == 0  # a restarted learner continues the update count
    assert policy_lag((0, 7), (1, 5)) is None  # published by the dead incarnation after its checkpoint
    assert policy_lag((2, 0), (1, 5)) is None


def test_queue_hands_out_segments_in_order_and_each_once():
    t = tables(capacity=100)
    for i in range(6):
        assert put(t, [seg(env_index=i)], i + 1)
    a, _ = t.sample_ppo(8, (0, 0), 0, timeout=1)
    b, _ = t.sample_ppo(8, (0, 0), 0, timeout=1)
    assert [s.env_index for s in a + b] == [0, 1, 2, 3]
    assert t.queue_transitions == 8 and t.c["consumed_segments_total"] == 4 and t.c["double_consumed_total"] == 0


def test_insert_blocks_while_full_until_the_learner_consumes():
    t = tables(capacity=8)
    put(t, [seg(), seg(env_index=1)], 1)  # full
    assert not put(t, [seg(env_index=2)], 2, timeout=0.3)  # blocked
    done = threading.Event()
    threading.Thread(target=lambda: (put(t, [seg(env_index=2)], 2), done.set()), daemon=True).start()
    time.sleep(0.2)
    assert not done.is_set()
    t.sample_ppo(4, (0, 0), 0, timeout=1)
    assert done.wait(2.0) and t.blocked["insert"] > 0.1


def test_segments_older_than_max_policy_lag_are_dropped_and_counted():
    t = tables(capacity=100)
    put(t, [seg(version=(0, 0)), seg(version=(0, 1), env_index=1), seg(version=(0, 3), env_index=2)], 1)
    got, dropped = t.sample_ppo(4, (0, 3), max_lag=1, timeout=1)
    assert dropped == 2 and [s.policy_version for s in got] == [(0, 3)]
    assert t.c["stale_dropped_segments_total"] == 2 and t.c["stale_dropped_transitions_total"] == 8
    assert t.sample_ppo(4, (0, 3), 1, timeout=0.2) is None  # nothing fresh left: times out


def test_rate_limiter_keeps_the_discriminator_at_the_embedded_ratio():
    t = tables(capacity=1000, spi=2.0, round_size=8, behind=1)  # 2 D samples per inserted transition
    assert t.sample_amp(8, timeout=0.2) is None  # nothing inserted: D may not run ahead
    put(t, [seg()], 1)  # 4 transitions → 8 samples allowed
    x, ahead = t.sample_amp(8, timeout=1)
    assert x.shape == (8, 4) and ahead == 0
    assert t.sample_amp(8, timeout=0.2) is None  # ahead again
    put(t, [seg(env_index=1)], 2)  # allowance 16, used 8: D is one round behind (= the limit) …
    assert put(t, [seg(env_index=2)], 3, timeout=0.3)  # … so this insert still goes in …
    assert not put(t, [seg(env_index=3)], 4, timeout=0.3)  # … and then D is 2 rounds behind: wait
    t.sample_amp(8, timeout=1)
    assert put(t, [seg(env_index=3)], 4, timeout=1)


def test_a_discriminator_round_sampling_after_the_next_batch_arrived_is_counted_as_ahead():
    # 1 D sample per inserted transition, rounds of 4 = one segment (the "batch") per round
    t = tables(capacity=1000, spi=1.0, round_size=4, behind=4)
    put(t, [seg()], 1)
    assert t.sample_amp(4, timeout=1)[1] == 0  # round 1 on batch 1 exactly: the embedded D's data
    put(t, [seg(env_index=1)], 2)
    put(t, [seg(env_index=2)], 3)  # the next batch is in before D samples for round 2
    assert t.sample_amp(4, timeout=1)[1] == 4  # round 2 holds batch 3 too (the one scored with it)
    assert t.sample_amp(4, timeout=1)[1] == 0  # round 3: caught up
    assert t.c["amp_rounds_ahead_total"] == 1 and t.c["amp_ahead_transitions_total"] == 4


def test_amp_table_draws_the_current_batch_fraction_from_the_newest_batch():
    t = ReplayTables(1000, PolicyFeatureReplay(100, 4, 0.5, recent_capacity=8), 1.0, 8, 100, amp_recent_fraction=1.0)  # ring = 8 transitions, all D samples
    for i in range(5):
        put(t, [seg(env_index=i, fill=float(i))], i + 1)
    x, _ = t.sample_amp(16, timeout=1)
    assert set(np.unique(x).tolist()) == {3.0, 4.0}  # only the last two segments (8 transitions)
    half = ReplayTables(1000, PolicyFeatureReplay(100, 4, 0.5, recent_capacity=4), 1.0, 8, 100, amp_recent_fraction=0.5)
    for i in range(5):
        put(half, [seg(env_index=i, fill=float(i))], i + 1)
    assert (half.sample_amp(20, timeout=1)[0] == 4.0).all(axis=1).sum() >= 10  # half from the newest batch


def test_tensor_codec_round_trips_and_rejects_what_it_cannot_be():
    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    assert np.array_equal(tensor_from_proto(tensor_to_proto(a), "x", "float32", (3, None)), a)
    t = tensor_to_proto(a)
    for bad, msg in [(dict(dtype="float64"), "dtype"), (dict(shape=[4, 3]), "shape"), (dict(data=t.data[:-1]), "bytes")]:
        u = type(t)()
        u.CopyFrom(t)
        for k, v in bad.items():
            if k == "shape":
                del u.shape[:]
                u.shape.extend(v)
            else:
                setattr(u, k, v)
        with pytest.raises(WireError, match=msg):
            tensor_from_proto(u, "x", "float32", (3, 4))
    with pytest.raises(WireError, match="non-finite"):
        tensor_from_proto(tensor_to_proto(np.array([1.0, np.nan], dtype=np.float32)), "x", "float32", (2,))
    b = tensor_to_proto(np.array([True, False]))
    b.data = bytes([1, 7])
    with pytest.raises(WireError, match="0 or 1"):
        tensor_from_proto(b, "x", "bool", (2,))


def test_segment_codec_round_trips_and_checks_the_run_dimensions():
    s = seg(actor="act", version=(1, 5), env_index=3, fill=0.5)
    back = segment_from_proto(segment_to_proto(s), DIMS, T)
    assert back.policy_version == (1, 5) and back.actor_id == "act" and back.env_index == 3
    assert np.array_equal(back.amp_obs, s.amp_obs)
    with pytest.raises(WireError, match="obs: shape"):
        segment_from_proto(segment_to_proto(s), ModelDims(5, 2, 4), T)
    with pytest.raises(WireError, match="shape"):
        segment_from_proto(segment_to_proto(s), DIMS, T + 1)  # segments have the run's length


def test_queued_segments_go_out_as_the_bytes_that_came_in():
    """SamplePPO's response is built from the stored encodings: it must parse to the same response a
    re-encoding would give (tag, length prefix, and the stale count, including 0 and multi-byte varints)."""
    segs = [seg(actor="act", version=(0, k), env_index=k, fill=0.25 * k) for k in range(3)]
    protos = [segment_to_proto(s) for s in segs]
    for dropped in (0, 1, 300, 1 << 40):
        wire = sample_ppo_response_bytes([m.SerializeToString() for m in protos], dropped)
        assert pb.SamplePPOResponse.FromString(wire) == pb.SamplePPOResponse(segments=protos, stale_dropped=dropped)
    big = seg(fill=1.0)
    big.obs = np.ones((T, 3), np.float32)
    m = segment_to_proto(big)
    m.actor_id = "x" * 200  # a length prefix over 127 bytes takes two varint bytes
    assert pb.SamplePPOResponse.FromString(sample_ppo_response_bytes([m.SerializeToString()] * 2, 0)).segments[1] == m
    t = tables(capacity=100)
    put(t, segs, 1)
    got, _ = t.sample_ppo(12, (0, 2), 5, timeout=1)
    back = [segment_from_proto(pb.Segment.FromString(q.data), DIMS, T) for q in got]
    assert [b.env_index for b in back] == [0, 1, 2] and np.array_equal(back[2].obs, segs[2].obs)


def test_views_validate_like_copies_and_are_read_only():
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    v = tensor_view(tensor_to_proto(a), "x", "float32", (2, 3))
    assert np.array_equal(v, a) and not v.flags.writeable
    s = segment_from_proto(segment_to_proto(seg(fill=0.5)), DIMS, T, copy=False)
    assert not s.obs.flags.writeable and s.terminated.dtype == np.bool_
    with pytest.raises(WireError, match="non-finite"):
        tensor_view(tensor_to_proto(np.array([np.inf], np.float32)), "x", "float32", (1,))
