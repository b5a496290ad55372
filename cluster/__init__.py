"""What every amprl service shares: the wire codec, security, gRPC plumbing, the Redis weight store,
and the local launcher (``amprl cluster up | status``). No algorithm code: that lives in ``amprl``."""

import amprl  # noqa: F401,E402  (first: its process-wide settings, gRPC fork support off, precede `import grpc`)
