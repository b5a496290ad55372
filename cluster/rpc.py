"""gRPC plumbing shared by every service: servers (health, auth, TLS, message limits) and channels.

Security: with a token (``cluster.token_file``, or the ``AMPRL_TOKEN`` environment variable) every call must carry ``authorization: Bearer
<token>`` or it gets UNAUTHENTICATED — except the ``grpc.health.v1`` service, which orchestrators
probe without credentials. With ``cluster.tls_cert``/``tls_key`` servers speak TLS; with
``cluster.tls_ca`` as well they require client certificates signed by that CA (mutual TLS), and
clients verify the server against it.
"""

from __future__ import annotations

import hmac
import logging
import os
import socket
import time
from concurrent import futures
from pathlib import Path

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc

from amprl.config import ClusterConfig
from amprl.errors import AmprlError
from amprl.v1 import amprl_pb2 as pb
from amprl.v1 import amprl_pb2_grpc as pb_grpc

log = logging.getLogger("amprl")
HEALTH_PREFIX = "/grpc.health.v1.Health/"


TOKEN_ENV = "AMPRL_TOKEN"  # the token itself, for env files and Secrets exposed as env (token_file wins)


def read_token(cfg: ClusterConfig) -> str | None:
    if cfg.token_file is None:
        return os.environ.get(TOKEN_ENV, "").strip() or None
    try:
        token = Path(cfg.token_file).read_text().strip()
    except OSError as e:
        raise AmprlError(f"cluster.token_file {cfg.token_file}: cannot read it ({e.strerror})") from None
    if not token:
        raise AmprlError(f"cluster.token_file {cfg.token_file}: is empty")
    return token


def _read(path: str | None, what: str) -> bytes | None:
    if path is None:
        return None
    try:
        return Path(path).read_bytes()
    except OSError as e:
        raise AmprlError(f"cluster.{what} {path}: cannot read it ({e.strerror})") from None


class TokenInterceptor(grpc.ServerInterceptor):
    """Rejects calls without the right bearer token (constant-time compare); health checks pass."""

    def __init__(self, token: str):
        self.expected = f"Bearer {token}".encode()

        def deny(request, context):
            context.abort(grpc.StatusCode.UNAUTHENTICATED, "missing or wrong bearer token")

        self._deny = grpc.unary_unary_rpc_method_handler(deny)
        self._deny_stream = grpc.stream_stream_rpc_method_handler(lambda it, context: deny(None, context))

    def intercept_service(self, continuation, handler_call_details):
        if handler_call_details.method.startswith(HEALTH_PREFIX):
            return continuation(handler_call_details)
        got = dict(handler_call_details.invocation_metadata or ()).get("authorization", "")
        if hmac.compare_digest(got.encode(), self.expected):
            return continuation(handler_call_details)
        return self._deny_stream if handler_call_details.method.endswith("/Insert") else self._deny


def advertised_host(bind: str) -> str:
    """The name others reach a server by: this host's name when it binds every interface."""
    return socket.gethostname() if bind in ("0.0.0.0", "::", "[::]", "") else bind


def _code_name(context, default: str) -> str:
    code = context.code()
    return code.name if isinstance(code, grpc.StatusCode) else default


class MetricsInterceptor(grpc.ServerInterceptor):
    """``amprl_rpc_server_handled_seconds{method, code}`` for every call (a whole stream for streaming
    methods), outermost, so calls a token check refuses are counted too; health checks are not."""

    def __init__(self, telemetry):
        self.telemetry = telemetry

    def _observe(self, method: str, code: str, t0: float) -> None:
        self.telemetry.observe("amprl_rpc_server_handled_seconds", time.perf_counter() - t0, method=method, code=code)

    def intercept_service(self, continuation, handler_call_details):
        handler = continuation(handler_call_details)
        if handler is None or handler_call_details.method.startswith(HEALTH_PREFIX):
            return handler
        method = handler_call_details.method.rsplit("/", 1)[-1]
        kw = dict(request_deserializer=handler.request_deserializer, response_serializer=handler.response_serializer)
        if handler.unary_unary:
            inner = handler.unary_unary

            def unary(request, context):
                t0, code = time.perf_counter(), None
                try:
                    return inner(request, context)
                except BaseException:
                    code = _code_name(context, "UNKNOWN")
                    raise
                finally:
                    self._observe(method, code or _code_name(context, "OK"), t0)

            return grpc.unary_unary_rpc_method_handler(unary, **kw)
        if handler.stream_stream:
            inner_stream = handler.stream_stream

            def stream(request_iterator, context):
                t0, code = time.perf_counter(), None
                try:
                    yield from inner_stream(request_iterator, context)
                except BaseException:
                    code = _code_name(context, "UNKNOWN" if context.is_active() else "CANCELLED")
                    raise
                finally:
                    self._observe(method, code or _code_name(context, "OK"), t0)

            return grpc.stream_stream_rpc_method_handler(stream, **kw)
        return handler


def message_options(cfg: ClusterConfig) -> list[tuple[str, int]]:
    return [("grpc.max_send_message_length", cfg.max_message_bytes),
            ("grpc.max_receive_message_length", cfg.max_message_bytes)]


class Server:
    """A gRPC server with grpc.health.v1, optional token auth and TLS, bound to ``host:port``."""

    def __init__(self, cfg: ClusterConfig, port: int, max_workers: int = 16, host: str | None = None, telemetry=None):
        token = read_token(cfg)
        interceptors = ([MetricsInterceptor(telemetry)] if telemetry is not None else []) + (
            [TokenInterceptor(token)] if token else [])
        self.grpc = grpc.server(futures.ThreadPoolExecutor(max_workers=max_workers), interceptors=interceptors,
                                options=message_options(cfg))
        self.health = health.HealthServicer()
        health_pb2_grpc.add_HealthServicer_to_server(self.health, self.grpc)
        addr = f"{host or cfg.host}:{port}"
        if cfg.tls_cert or cfg.tls_key:
            if not (cfg.tls_cert and cfg.tls_key):
                raise AmprlError("cluster.tls_cert and cluster.tls_key must be given together")
            creds = grpc.ssl_server_credentials([(_read(cfg.tls_key, "tls_key"), _read(cfg.tls_cert, "tls_cert"))],
                                                root_certificates=_read(cfg.tls_ca, "tls_ca"),
                                                require_client_auth=cfg.tls_ca is not None)
            self.port = self.grpc.add_secure_port(addr, creds)
        else:
            self.port = self.grpc.add_insecure_port(addr)
        if self.port == 0:
            raise AmprlError(f"cannot listen on {addr} (port in use?)")
        self.address = f"{advertised_host(host or cfg.host)}:{self.port}"

    def start(self, service_names: list[str]) -> None:
        self.grpc.start()
        for name in ["", *service_names]:
            self.health.set(name, health_pb2.HealthCheckResponse.SERVING)

    def stop(self, grace: float = 2.0) -> None:
        self.health.enter_graceful_shutdown()
        # bounded: a stream whose request bytes failed to deserialize can keep grpc's stop event unset
        self.grpc.stop(grace).wait(timeout=grace + 3.0)


class _BearerAuth(grpc.AuthMetadataPlugin):
    def __init__(self, token: str):
        self.token = token

    def __call__(self, context, callback):
        callback((("authorization", f"Bearer {self.token}"),), None)


def channel(cfg: ClusterConfig, address: str, token: str | None = None, tls_ca: bytes | None = None,
            client_cert: tuple[bytes, bytes] | None = None) -> grpc.Channel:
    """A channel to ``address`` with the cluster's limits, TLS (when configured) and token."""
    token = token if token is not None else read_token(cfg)
    opts = message_options(cfg)
    ca = tls_ca if tls_ca is not None else _read(cfg.tls_ca, "tls_ca")
    if cfg.tls_cert or ca is not None:
        key, cert = client_cert if client_cert else (_read(cfg.tls_key, "tls_key"), _read(cfg.tls_cert, "tls_cert"))
        creds = grpc.ssl_channel_credentials(root_certificates=ca, private_key=key, certificate_chain=cert)
        if token:
            creds = grpc.composite_channel_credentials(creds, grpc.metadata_call_credentials(_BearerAuth(token)))
        return grpc.secure_channel(address, creds, options=opts)
    ch = grpc.insecure_channel(address, options=opts)
    if token:  # call credentials need a secure channel; on plain channels the token rides as metadata
        ch = grpc.intercept_channel(ch, _MetadataInterceptor(token))
    return ch


class _MetadataInterceptor(grpc.UnaryUnaryClientInterceptor, grpc.StreamStreamClientInterceptor,
                           grpc.UnaryStreamClientInterceptor, grpc.StreamUnaryClientInterceptor):
    def __init__(self, token: str):
        self.md = ("authorization", f"Bearer {token}")

    def _details(self, d):  # grpc hands interceptors a namedtuple of the call details
        return d._replace(metadata=list(d.metadata or []) + [self.md])

    def intercept_unary_unary(self, continuation, d, request):
        return continuation(self._details(d), request)

    def intercept_stream_stream(self, continuation, d, it):
        return continuation(self._details(d), it)

    def intercept_unary_stream(self, continuation, d, request):
        return continuation(self._details(d), request)

    def intercept_stream_unary(self, continuation, d, it):
        return continuation(self._details(d), it)


def wait_healthy(ch: grpc.Channel, service: str = "", timeout: float = 60.0) -> None:
    """Block until the server behind ``ch`` reports SERVING (raises AmprlError after ``timeout``)."""
    stub = health_pb2_grpc.HealthStub(ch)
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        try:
            r = stub.Check(health_pb2.HealthCheckRequest(service=service), timeout=2.0)
            if r.status == health_pb2.HealthCheckResponse.SERVING:
                return
        except grpc.RpcError as e:
            last = e.code().name
        time.sleep(0.1)
    raise AmprlError(f"service not healthy after {timeout:.0f} s ({last or 'not serving'})")


class StatusService(pb_grpc.StatusServicer):
    def __init__(self, role: str, get):
        self.role, self.get = role, get

    def Get(self, request, context):
        version, samples, rate, run_dir = self.get()
        return pb.StatusResponse(role=self.role, version=pb.PolicyVersion(incarnation=int(version[0]), updates=int(version[1])), samples=samples,
                                 samples_per_second=rate, run_dir=str(run_dir))
