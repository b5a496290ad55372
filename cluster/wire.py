"""numpy ↔ protobuf: ``Tensor`` (raw little-endian bytes) and ``Segment``, validated on the way in.

Everything read from the network goes through :func:`tensor_view` (or its copying
:func:`tensor_from_proto`) or :func:`segment_from_proto`, which check dtype, shape (against the run's dimensions), byte length and finiteness and raise
:class:`WireError` with the reason; nothing is unpickled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from amprl.algo.rollout import EPISODE_KEYS, Rollout
from amprl.builder import ModelDims
from amprl.v1 import amprl_pb2 as pb

DTYPES = {"float32": np.float32, "float64": np.float64, "int64": np.int64, "int32": np.int32, "bool": np.bool_}


class WireError(ValueError):
    """A message that does not describe what it claims: the reason goes back as INVALID_ARGUMENT."""


def tensor_to_proto(a: np.ndarray) -> pb.Tensor:
    a = np.asarray(a)
    name = a.dtype.name
    if name not in DTYPES:
        raise TypeError(f"dtype {name} is not sent on the wire")
    return pb.Tensor(dtype=name, shape=list(a.shape), data=np.ascontiguousarray(a).astype(a.dtype.newbyteorder("<")).tobytes())


_WIRE_DTYPES = {name: (np.dtype(np.uint8) if name == "bool" else np.dtype(t).newbyteorder("<")) for name, t in DTYPES.items()}


def tensor_view(t: pb.Tensor, field: str, dtype: str, shape: tuple, check: bool = True) -> np.ndarray:
    """The validated contents of ``t`` as a read-only view of its bytes (no copy).
    ``shape`` may hold ``None`` for a free dimension (it must still be >= 0 and bounded by the bytes).
    ``check=False`` skips the scans of the values (finite floats, 0/1 bools) for data a replay already
    validated; dtype, shape and byte length are always checked (they make the view safe)."""
    if t.dtype != dtype:
        raise WireError(f"{field}: dtype '{t.dtype}', expected '{dtype}'")
    got = tuple(t.shape)
    ok = len(got) == len(shape)
    if ok:
        for g, want in zip(got, shape):
            if g < 0 or (want is not None and g != want):
                ok = False
                break
    if not ok:
        raise WireError(f"{field}: shape {list(got)}, expected {[('*' if s is None else s) for s in shape]}")
    dt = _WIRE_DTYPES[dtype]
    data = t.data
    if len(data) != math.prod(got) * dt.itemsize:
        raise WireError(f"{field}: {len(data)} bytes for shape {list(got)} of {dtype} (needs {math.prod(got) * dt.itemsize})")
    a = np.frombuffer(data, dtype=dt).reshape(got)
    if dtype == "bool":
        if check and a.size and a.max() > 1:
            raise WireError(f"{field}: bool bytes must be 0 or 1")
        return a.view(np.bool_)
    if check and a.size and dt.kind == "f" and not np.isfinite(a).all():
        raise WireError(f"{field}: non-finite values")
    return a


def tensor_from_proto(t: pb.Tensor, field: str, dtype: str, shape: tuple, check: bool = True) -> np.ndarray:
    """Like :func:`tensor_view`, as a writable native-order copy."""
    return tensor_view(t, field, dtype, shape, check).astype(DTYPES[dtype])


def version_tuple(v: pb.PolicyVersion) -> tuple[int, int]:
    return (int(v.incarnation), int(v.updates))


def version_proto(v: tuple[int, int]) -> pb.PolicyVersion:
    return pb.PolicyVersion(incarnation=int(v[0]), updates=int(v[1]))


@dataclass
class SegmentData:
    """One env's T steps, as numpy (``[T, ...]``), with the version and origin (read-only views of a
    message's bytes when decoded with ``copy=False``)."""

    obs: np.ndarray
    next_obs: np.ndarray
    actions: np.ndarray
    log_probs: np.ndarray
    task_rewards: np.ndarray
    amp_obs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    policy_version: tuple[int, int]
    actor_id: str
    env_index: int
    episodes: dict

    @property
    def steps(self) -> int:
        return len(self.next_obs)


def rollout_segments(rollout: Rollout, actor_id: str) -> list[SegmentData]:
    """Split a ``[T, N]`` rollout into N segments (one per env); the stats of each ended episode
    travel with its env's segment (``rollout.episodes["env_ids"]``)."""
    T, N = rollout.task_rewards.shape
    ep = rollout.episodes
    env_ended = np.asarray(ep.get("env_ids", np.zeros(0, dtype=np.int64)))
    out = []
    for i in range(N):
        sel = env_ended == i
        out.append(SegmentData(
            obs=rollout.obs[:, i].numpy(), next_obs=rollout.next_obs[:, i].numpy(), actions=rollout.actions[:, i].numpy(),
            log_probs=rollout.log_probs[:, i].numpy(), task_rewards=rollout.task_rewards[:, i].numpy(),
            amp_obs=rollout.amp_obs[:, i].numpy(), terminated=rollout.terminated[:, i].numpy(),
            truncated=rollout.truncated[:, i].numpy(), policy_version=tuple(rollout.policy_version), actor_id=actor_id,
            env_index=i, episodes={k: np.asarray(ep[k])[sel] if len(env_ended) else np.zeros(0) for k in EPISODE_KEYS}))
    return out


_EP_DTYPES = {"length": "int64", "task_return": "float32", "normalized_task_return": "float32", "terminated": "bool"}
_NO_EPISODES = {k: np.zeros(0, dtype=DTYPES[d]) for k, d in _EP_DTYPES.items()}
for _a in _NO_EPISODES.values():
    _a.flags.writeable = False  # shared by every segment in which no episode ended


def segment_to_proto(s: SegmentData, frame_dim: int | None = None) -> pb.Segment:
    """The wire message of a segment. ``frame_dim`` (the size of one Φ frame, amp_obs_dim / K): the
    compact encoding (each state once, see the .proto); None: the full one."""
    f32 = lambda a: tensor_to_proto(np.asarray(a, dtype=np.float32))  # noqa: E731
    eps = pb.EpisodeStats(**{k: tensor_to_proto(np.asarray(s.episodes[k]).astype(_EP_DTYPES[k])) for k in EPISODE_KEYS})
    m = pb.Segment(next_obs=f32(s.next_obs), actions=f32(s.actions), log_probs=f32(s.log_probs),
                   task_rewards=f32(s.task_rewards), terminated=tensor_to_proto(np.asarray(s.terminated, dtype=bool)),
                   truncated=tensor_to_proto(np.asarray(s.truncated, dtype=bool)),
                   policy_version=version_proto(s.policy_version), actor_id=s.actor_id, env_index=s.env_index,
                   episodes=eps)
    if frame_dim is None:
        m.obs.CopyFrom(f32(s.obs))
        m.amp_obs.CopyFrom(f32(s.amp_obs))
        return m
    obs, nxt, amp = np.asarray(s.obs), np.asarray(s.next_obs), np.asarray(s.amp_obs)
    D = frame_dim
    restart = np.ones(len(obs), dtype=bool)
    restart[1:] = np.any(obs[1:] != nxt[:-1], axis=1)
    steps = np.flatnonzero(restart).astype(np.int32)
    m.obs_restart.CopyFrom(f32(obs[steps]))
    m.obs_restart_steps.CopyFrom(tensor_to_proto(steps))
    amp_restart = np.ones(len(amp), dtype=bool)
    amp_restart[1:] = np.any(amp[1:, :-D] != amp[:-1, D:], axis=1)
    steps = np.flatnonzero(amp_restart).astype(np.int32)
    m.amp_frames.CopyFrom(f32(amp[:, -D:]))
    m.amp_restart.CopyFrom(f32(amp[steps]))
    m.amp_restart_steps.CopyFrom(tensor_to_proto(steps))
    return m


def _restart_steps(t: pb.Tensor, field: str, T: int, get) -> np.ndarray:
    steps = get(t, field, "int32", (None,))
    if len(steps) == 0 or steps[0] != 0 or steps[-1] >= T or (len(steps) > 1 and (steps[1:] <= steps[:-1]).any()):
        raise WireError(f"{field}: must start at 0, increase, and stay below {T}")
    return steps


def _compact_states(m: pb.Segment, dims: ModelDims, T: int, next_obs: np.ndarray, get,
                    need_obs: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
    """obs ``[T, obs_dim]`` (None unless ``need_obs``: validated only) and amp_obs ``[T, amp_obs_dim]`` of
    a compact segment, rebuilt (new arrays)."""
    steps = _restart_steps(m.obs_restart_steps, "obs_restart_steps", T, get)
    restart = get(m.obs_restart, "obs_restart", "float32", (len(steps), dims.obs_dim))
    obs = None
    if need_obs:
        obs = np.empty((T, dims.obs_dim), dtype=np.float32)
        obs[1:] = next_obs[:-1]
        obs[steps] = restart
    frames = get(m.amp_frames, "amp_frames", "float32", (T, None))
    D = frames.shape[1]
    if D == 0 or dims.amp_obs_dim % D:
        raise WireError(f"amp_frames: frame size {D} does not divide amp_obs_dim {dims.amp_obs_dim}")
    K = dims.amp_obs_dim // D
    steps = _restart_steps(m.amp_restart_steps, "amp_restart_steps", T, get)
    rows = get(m.amp_restart, "amp_restart", "float32", (len(steps), dims.amp_obs_dim))
    if not (rows[:, -D:] == frames[steps]).all():
        raise WireError("amp_restart: a row's newest frame differs from amp_frames at its step")
    # one stream of frames (each restart's K frames, then the new frames up to the next restart) and, per
    # step, where its window of K frames starts in it: one gather builds every row
    ends = np.append(steps[1:], T)
    pieces = []
    for j, start in enumerate(steps):
        pieces += [rows[j].reshape(K, D), frames[start + 1:ends[j]]]
    stream = np.concatenate(pieces)
    run_len = ends - steps
    offsets = np.concatenate([[0], np.cumsum(run_len + K - 1)[:-1]])
    window = np.repeat(offsets - steps, run_len) + np.arange(T)
    amp = stream[window[:, None] + np.arange(K)]
    return obs, amp.reshape(T, K * D)


def segment_from_proto(m: pb.Segment, dims: ModelDims, steps: int, max_env_index: int = 1 << 20,
                       copy: bool = True, check: bool = True, need_obs: bool = True) -> SegmentData:
    """Validate a received segment (either encoding) against the run's dimensions and segment length
    ``steps``. With ``copy=False`` the arrays are read-only views of the message's bytes where the
    encoding allows (a compact segment's obs and amp_obs are rebuilt). ``check=False``: for a segment
    the replay already validated (shapes and lengths are still checked, the values are not scanned).
    ``need_obs=False`` (the replay, which keeps the bytes and needs only the AMP rows): a compact segment's
    obs are validated, not rebuilt (``obs`` is then None)."""
    T = steps
    get = (lambda *a: tensor_from_proto(*a, check=check)) if copy else (lambda *a: tensor_view(*a, check=check))
    arrays = {
        "next_obs": get(m.next_obs, "next_obs", "float32", (T, dims.obs_dim)),
        "actions": get(m.actions, "actions", "float32", (T, dims.action_dim)),
        "log_probs": get(m.log_probs, "log_probs", "float32", (T,)),
        "task_rewards": get(m.task_rewards, "task_rewards", "float32", (T,)),
        "terminated": get(m.terminated, "terminated", "bool", (T,)),
        "truncated": get(m.truncated, "truncated", "bool", (T,)),
    }
    if m.HasField("obs_restart"):
        if m.HasField("obs") or m.HasField("amp_obs"):
            raise WireError("a segment is either compact (obs_restart, amp_frames) or full (obs, amp_obs), not both")
        arrays["obs"], arrays["amp_obs"] = _compact_states(m, dims, T, arrays["next_obs"], get, need_obs)
    else:
        arrays["obs"] = get(m.obs, "obs", "float32", (T, dims.obs_dim))
        arrays["amp_obs"] = get(m.amp_obs, "amp_obs", "float32", (T, dims.amp_obs_dim))
    ended = arrays["terminated"] | arrays["truncated"]
    if ended.any():
        if (arrays["terminated"] & arrays["truncated"]).any():
            raise WireError("a step is both terminated and truncated")
        n_ended = int(ended.sum())
        eps = {k: get(getattr(m.episodes, k), f"episodes.{k}", _EP_DTYPES[k], (n_ended,)) for k in EPISODE_KEYS}
    else:  # (most segments: no episode ended; each stats tensor must then be empty)
        for k in EPISODE_KEYS:
            t = getattr(m.episodes, k)
            if t.dtype != _EP_DTYPES[k] or list(t.shape) != [0] or t.data:
                get(t, f"episodes.{k}", _EP_DTYPES[k], (0,))  # (raises with the reason)
        eps = _NO_EPISODES
    if len(eps["length"]) and (eps["length"].min() < 1):
        raise WireError("episodes.length: lengths must be >= 1")
    if not m.actor_id or len(m.actor_id) > 200:
        raise WireError("actor_id: must be 1–200 characters")
    if not 0 <= m.env_index < max_env_index:
        raise WireError(f"env_index: {m.env_index} out of range")
    v = version_tuple(m.policy_version)
    if v[0] < 0 or v[1] < 0:
        raise WireError(f"policy_version: {v} must be non-negative")
    return SegmentData(**arrays, policy_version=v, actor_id=m.actor_id, env_index=int(m.env_index), episodes=eps)


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b, n = n & 0x7F, n >> 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _read_varint(b: memoryview, i: int) -> tuple[int, int]:
    n = shift = 0
    while True:
        if i >= len(b) or shift > 63:
            raise WireError("a truncated or overlong varint")
        byte = b[i]
        i += 1
        n |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return n, i
        shift += 7


INSERT_SEGMENTS_FIELD = 3  # InsertRequest.segments (a test checks it against the descriptor)


def split_insert(raw: bytes) -> tuple[pb.InsertRequest, list[bytes]]:
    """An encoded InsertRequest as (its other fields, the bytes of each segment as received): the replay
    keeps and hands out those bytes, so a segment is decoded once (to validate it) and never re-encoded."""
    b = memoryview(raw)
    header = bytearray()
    segments = []
    i = 0
    while i < len(b):
        start = i
        tag, i = _read_varint(b, i)
        field, wire_type = tag >> 3, tag & 7
        if wire_type == 0:
            _, i = _read_varint(b, i)
        elif wire_type == 2:
            n, i = _read_varint(b, i)
            if i + n > len(b):
                raise WireError("a length-delimited field runs past the end of the message")
            if field == INSERT_SEGMENTS_FIELD:
                segments.append(bytes(b[i:i + n]))
                i += n
                continue
            i += n
        elif wire_type in (1, 5):
            i += 8 if wire_type == 1 else 4
        else:
            raise WireError(f"wire type {wire_type} is not used by InsertRequest")
        header += b[start:i]
    if i != len(b):
        raise WireError("a field runs past the end of the message")
    return pb.InsertRequest.FromString(bytes(header)), segments


def sample_ppo_response_bytes(segments: list[bytes], stale_dropped: int) -> bytes:
    """The wire encoding of ``SamplePPOResponse(segments, stale_dropped)`` built from segments that are
    already encoded (as the replay received them): field 1 is length-delimited, so a repeated message
    field is the concatenation of ``tag · length · bytes``. Nothing is decoded or re-encoded."""
    parts = []
    for b in segments:
        parts += [b"\x0a", _varint(len(b)), b]
    if stale_dropped:
        parts += [b"\x10", _varint(stale_dropped)]
    return b"".join(parts)


def segments_to_rollout(segs: list[SegmentData]) -> Rollout:
    """Stack N segments of equal length T into a ``[T, N]`` Rollout (the version is the oldest one's)."""
    st = lambda k: torch.from_numpy(np.stack([getattr(s, k) for s in segs], axis=1))  # noqa: E731
    eps = {k: np.concatenate([s.episodes[k] for s in segs]) for k in EPISODE_KEYS}
    return Rollout(obs=st("obs"), actions=st("actions"), log_probs=st("log_probs"), task_rewards=st("task_rewards"),
                   amp_obs=st("amp_obs"), next_obs=st("next_obs"), terminated=st("terminated"), truncated=st("truncated"),
                   policy_version=min(s.policy_version for s in segs), episodes=eps)
