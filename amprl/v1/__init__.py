"""Generated wire protocol (``proto/amprl/v1/amprl.proto``): messages and gRPC stubs for the services.

Do not edit the ``*_pb2*`` files: regenerate them with ``python proto/generate.py``. The core library
never imports this package; only the services do.
"""
