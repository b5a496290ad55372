"""What every amprl service shares: the wire codec, security, gRPC plumbing, the Redis weight store,
and the local launcher (``amprl cluster up | status``). No algorithm code: that lives in ``amprl``."""
