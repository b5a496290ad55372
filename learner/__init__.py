"""learner service: gRPC/Redis/metrics wiring around the amprl core (see its issue)."""
