"""The replay server in this process, real gRPC on loopback and real Redis: malformed Inserts (fuzz),
bearer token, TLS and mutual TLS with a CA made here, and the generated code's freshness."""

from __future__ import annotations

import subprocess
import sys
import uuid

import grpc
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amprl.algo.rollout import Rollout
from amprl.config import Config
from amprl.v1 import amprl_pb2 as pb
from amprl.v1 import amprl_pb2_grpc as pb_grpc
from cluster.rpc import Server, channel
from cluster.store import Store
from cluster.wire import rollout_segments, segment_from_proto, segment_to_proto
from replay.server import ReplayService, add_to_server
from tests.conftest import REPO
from tests.integration.cluster_procs import REDIS_URL, TINY

T = 32


def make_cfg(**cluster) -> Config:
    cfg = Config.load(overrides=[*TINY, "amp.updates_per_iteration=0", "cluster.queue_capacity_batches=10000"])
    cfg.cluster = cfg.cluster.model_copy(update=cluster)
    return cfg


class LiveReplay:
    def __init__(self, cfg: Config):
        self.store = Store(REDIS_URL, f"test-{uuid.uuid4().hex[:10]}")
        self.service = ReplayService(cfg, self.store)
        self.server = Server(cfg.cluster, 0)
        add_to_server(self.service, self.server.grpc)
        self.server.start(["amprl.v1.Replay"])
        self.address = self.server.address
        self.dims = self.service.dims

    def close(self):
        self.service.tables.close()
        self.server.stop(0)
        self.store.clear_run()


def valid_segment(dims, actor="a", seed=0) -> pb.Segment:
    g = torch.Generator().manual_seed(seed)
    f = lambda *s: torch.randn(T, 1, *s, generator=g)  # noqa: E731
    term = torch.zeros(T, 1, dtype=torch.bool)
    term[5] = True
    ro = Rollout(obs=f(dims.obs_dim), actions=f(dims.action_dim), log_probs=f(), task_rewards=f(),
                 amp_obs=f(dims.amp_obs_dim), next_obs=f(dims.obs_dim), terminated=term,
                 truncated=torch.zeros(T, 1, dtype=torch.bool), policy_version=(0, 0),
                 episodes={"length": np.array([6]), "task_return": np.array([0.5]),
                           "normalized_task_return": np.array([0.1]), "terminated": np.array([True]),
                           "env_ids": np.array([0])})
    return segment_to_proto(rollout_segments(ro, actor)[0])


def insert_once(stub, req, timeout=10.0):
    """One Insert stream with one message: the status code and the acks."""
    req.flush = True
    try:
        acks = list(stub.Insert(iter([req]), timeout=timeout))
        return grpc.StatusCode.OK, acks
    except grpc.RpcError as e:
        return e.code(), e.details()


@pytest.fixture(scope="module")
def replay():
    r = LiveReplay(make_cfg())
    yield r
    r.close()


def test_a_valid_message_is_stored_once_and_a_resend_is_acked_not_stored(replay):
    stub = pb_grpc.ReplayStub(channel(Config().cluster, replay.address))
    seg = valid_segment(replay.dims, actor="resender")
    before = stub.Info(pb.InfoRequest()).inserted_segments_total
    for _ in range(3):
        code, acks = insert_once(stub, pb.InsertRequest(actor_id="resender", seq_no=1, segments=[seg]))
        assert code == grpc.StatusCode.OK and acks[-1].acked_through == 1
    info = stub.Info(pb.InfoRequest())
    assert info.inserted_segments_total == before + 1 and info.duplicate_messages_total >= 2


TENSOR_FIELDS = ["obs", "next_obs", "actions", "log_probs", "task_rewards", "amp_obs", "terminated", "truncated"]


def mutate(seg: pb.Segment, dims, op: str, field: str, n: int, data: bytes) -> pb.InsertRequest:
    s = pb.Segment()
    s.CopyFrom(seg)
    req = pb.InsertRequest(actor_id="fuzz-" + uuid.uuid4().hex[:8], seq_no=1 + n % 5)
    s.actor_id = req.actor_id
    t = getattr(s, field)
    if op == "dtype":
        t.dtype = ["float16", "int8", "", "float64", "object", "bool", "uint32"][n % 7]
    elif op == "shape":
        t.shape[n % len(t.shape)] = [-1, 0, 10**12, T + 1, 3][n % 5]
    elif op == "rank":
        t.shape.append(1 + n % 3)
    elif op == "truncate":
        t.data = t.data[: max(0, len(t.data) - 1 - n % 64)]
    elif op == "extend":
        t.data = t.data + data[:1 + n % 16]
    elif op == "garbage":
        t.data = (data * (len(t.data) // len(data) + 1))[: len(t.data)]  # right length, random content
    elif op == "nan":
        a = np.frombuffer(t.data, dtype="<f4").copy() if t.dtype == "float32" else None
        if a is None:
            t.dtype = "float32"
        else:
            a[n % len(a)] = [np.nan, np.inf, -np.inf][n % 3]
            t.data = a.tobytes()
    elif op == "actor":
        req.actor_id = ["", "x" * 300, "someone-else"][n % 3]
    elif op == "seq":
        req.seq_no = -(n % 3)
    elif op == "empty":
        req.ClearField("segments")
        return req
    elif op == "env_index":
        s.env_index = [-1, 1 << 30][n % 2]
    elif op == "version":
        s.policy_version.updates = -1 - n
    elif op == "episodes":
        s.episodes.length.shape[0] = 3 + n % 4
    elif op == "both_flags":
        s.truncated.CopyFrom(s.terminated)
    req.segments.append(s)
    return req


OPS = ["dtype", "shape", "rank", "truncate", "extend", "garbage", "nan", "actor", "seq", "empty", "env_index",
       "version", "episodes", "both_flags"]


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow], derandomize=True)
@given(batch=st.lists(st.tuples(st.sampled_from(OPS), st.sampled_from(TENSOR_FIELDS), st.integers(0, 10**6),
                                st.binary(min_size=1, max_size=64)), min_size=50, max_size=50))
def test_fuzzed_inserts_always_get_a_status_and_the_server_keeps_serving(replay, batch):
    """100 × 50 = 5,000 malformed messages (every op × field pair about 35 times), each on its own stream: every one ends with
    INVALID_ARGUMENT (or OK when the mutation left it valid), none with UNKNOWN (an unhandled
    server error), and every rejection is counted."""
    stub = pb_grpc.ReplayStub(channel(Config().cluster, replay.address))
    seg = valid_segment(replay.dims)
    rejected_before = stub.Info(pb.InfoRequest()).invalid_messages_total
    rejected = 0
    for op, field, n, data in batch:
        code, detail = insert_once(stub, mutate(seg, replay.dims, op, field, n, data))
        assert code in (grpc.StatusCode.OK, grpc.StatusCode.INVALID_ARGUMENT), (op, field, code, detail)
        if code == grpc.StatusCode.INVALID_ARGUMENT:
            rejected += 1
            assert detail.startswith("seq_no ")
    assert stub.Info(pb.InfoRequest()).invalid_messages_total == rejected_before + rejected


COMPACT_FIELDS = ["next_obs", "actions", "log_probs", "task_rewards", "terminated", "truncated", "obs_restart",
                  "obs_restart_steps", "amp_frames", "amp_restart", "amp_restart_steps"]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow], derandomize=True)
@given(batch=st.lists(st.tuples(st.sampled_from(OPS), st.sampled_from(COMPACT_FIELDS), st.integers(0, 10**6),
                                st.binary(min_size=1, max_size=64)), min_size=50, max_size=50))
def test_fuzzed_compact_inserts_always_get_a_status_and_the_server_keeps_serving(replay, batch):
    """The compact encoding's fields, fuzzed the same way (2,000 messages): INVALID_ARGUMENT or OK, never
    an unhandled error, every rejection counted."""
    stub = pb_grpc.ReplayStub(channel(Config().cluster, replay.address))
    full = valid_segment(replay.dims)
    back = segment_from_proto(full, replay.dims, T)
    seg = segment_to_proto(back, frame_dim=replay.dims.amp_obs_dim // 2)
    assert seg.HasField("obs_restart")
    rejected_before = stub.Info(pb.InfoRequest()).invalid_messages_total
    rejected = 0
    for op, field, n, data in batch:
        code, detail = insert_once(stub, mutate(seg, replay.dims, op, field, n, data))
        assert code in (grpc.StatusCode.OK, grpc.StatusCode.INVALID_ARGUMENT), (op, field, code, detail)
        rejected += code == grpc.StatusCode.INVALID_ARGUMENT
    assert stub.Info(pb.InfoRequest()).invalid_messages_total == rejected_before + rejected


def test_a_rejection_names_its_seq_no_in_the_trailing_metadata(replay):
    """The actor drops the message the replay names: the seq_no travels as structured metadata, not text."""
    from cluster.waiting import REJECTED_SEQ_KEY, rejected_seq

    stub = pb_grpc.ReplayStub(channel(Config().cluster, replay.address))
    req = mutate(valid_segment(replay.dims), replay.dims, "nan", "obs", 0, b"x")
    req.seq_no = 987654
    req.flush = True
    with pytest.raises(grpc.RpcError) as e:
        list(stub.Insert(iter([req]), timeout=10))
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert dict(e.value.trailing_metadata())[REJECTED_SEQ_KEY] == "987654"
    assert rejected_seq(e.value) == 987654


def test_bytes_that_are_not_a_message_get_a_status(replay):
    ch = channel(Config().cluster, replay.address)
    raw = ch.stream_stream("/amprl.v1.Replay/Insert", request_serializer=lambda b: b, response_deserializer=lambda b: b)
    rng = np.random.default_rng(0)
    for i in range(200):
        try:
            list(raw(iter([rng.bytes(int(rng.integers(1, 400)))]), timeout=10))
            code = grpc.StatusCode.OK
        except grpc.RpcError as e:
            code = e.code()
        assert code in (grpc.StatusCode.INTERNAL, grpc.StatusCode.INVALID_ARGUMENT, grpc.StatusCode.OK), code
    assert pb_grpc.ReplayStub(ch).Info(pb.InfoRequest(), timeout=10).queue_capacity_transitions > 0


def test_bearer_token_missing_or_wrong_is_unauthenticated(tmp_path):
    (tmp_path / "token").write_text("s3cret\n")
    (tmp_path / "wrong").write_text("guess\n")
    r = LiveReplay(make_cfg(token_file=str(tmp_path / "token")))
    try:
        for token_file in (None, str(tmp_path / "wrong")):
            cc = Config().cluster.model_copy(update={"token_file": token_file})
            stub = pb_grpc.ReplayStub(channel(cc, r.address))
            with pytest.raises(grpc.RpcError) as e:
                stub.Info(pb.InfoRequest(), timeout=10)
            assert e.value.code() == grpc.StatusCode.UNAUTHENTICATED
            code, _ = insert_once(stub, pb.InsertRequest(actor_id="x", seq_no=1, segments=[valid_segment(r.dims, "x")]))
            assert code == grpc.StatusCode.UNAUTHENTICATED
        ok = pb_grpc.ReplayStub(channel(Config().cluster.model_copy(update={"token_file": str(tmp_path / "token")}),
                                        r.address))
        assert ok.Info(pb.InfoRequest(), timeout=10).queue_capacity_transitions > 0
        from grpc_health.v1 import health_pb2, health_pb2_grpc  # probes need no token

        h = health_pb2_grpc.HealthStub(channel(Config().cluster, r.address))
        assert h.Check(health_pb2.HealthCheckRequest(), timeout=10).status == health_pb2.HealthCheckResponse.SERVING
    finally:
        r.close()


def openssl(*args, cwd):
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """A CA, a server certificate for 127.0.0.1 and a client certificate, all signed by the CA."""
    d = tmp_path_factory.mktemp("pki")
    openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
            "-subj", "/CN=amprl-test-ca", cwd=d)
    (d / "san.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    for name in ("server", "client"):
        openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj",
                f"/CN={name}", cwd=d)
        openssl("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out",
                f"{name}.pem", "-days", "2", "-extfile", "san.cnf", cwd=d)
    return d


def test_mutual_tls_with_a_ca_made_here(pki):
    r = LiveReplay(make_cfg(tls_cert=str(pki / "server.pem"), tls_key=str(pki / "server.key"), tls_ca=str(pki / "ca.pem")))
    try:
        client = Config().cluster.model_copy(update={"tls_cert": str(pki / "client.pem"), "tls_key": str(pki / "client.key"),
                                                     "tls_ca": str(pki / "ca.pem")})
        assert pb_grpc.ReplayStub(channel(client, r.address)).Info(pb.InfoRequest(), timeout=10).queue_capacity_transitions
        no_cert = Config().cluster.model_copy(update={"tls_ca": str(pki / "ca.pem")})  # trusts the server, has no cert
        plain = Config().cluster  # no TLS at all
        for cc in (no_cert, plain):
            with pytest.raises(grpc.RpcError) as e:
                pb_grpc.ReplayStub(channel(cc, r.address)).Info(pb.InfoRequest(), timeout=5)
            assert e.value.code() == grpc.StatusCode.UNAVAILABLE
    finally:
        r.close()


def test_checked_in_generated_code_matches_the_proto_files(tmp_path):
    subprocess.run([sys.executable, "proto/generate.py", "--out", str(tmp_path)], cwd=REPO, check=True, capture_output=True)
    fresh = sorted((tmp_path / "amprl" / "v1").glob("*_pb2*"))
    assert [p.name for p in fresh] == ["amprl_pb2.py", "amprl_pb2.pyi", "amprl_pb2_grpc.py"]
    for p in fresh:
        assert (REPO / "amprl" / "v1" / p.name).read_bytes() == p.read_bytes(), \
            f"amprl/v1/{p.name} is stale: run `python proto/generate.py`"
