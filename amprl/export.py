"""ONNX export of a trained policy, observation normaliser baked in: ``action = policy(obs_raw)``.

Input ``obs`` float32 ``[batch, obs_dim]`` (raw env observations), output ``action`` float32
``[batch, action_dim]`` (28 for the humanoid): the deterministic (mean) action in the env's normalised [-1, 1] action space.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from amprl.builder import load_trained_run


class _Deterministic(torch.nn.Module):
    def __init__(self, policy):
        super().__init__()
        self.policy = policy

    def forward(self, obs):
        return self.policy.mean(obs)


def export_onnx(run_dir: str | Path, out: str | Path) -> tuple[Path, int, int]:
    """Write the ONNX file; returns (its path, the observation size, the action size)."""
    run = load_trained_run(run_dir)
    policy, env = run.policy, run.env
    policy.eval()
    model = _Deterministic(policy).float()
    for b in policy.obs_norm.buffers():
        b.data = b.data.float()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(2, env.obs_dim)
    torch.onnx.export(model, (dummy,), str(out), input_names=["obs"], output_names=["action"],
                      dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}}, dynamo=False)
    return out, env.obs_dim, env.action_dim


def check_onnx(run_dir: str | Path, onnx_path: str | Path, num: int = 64, seed: int = 0) -> float:
    """Max |onnxruntime − torch| over random observations."""
    import onnxruntime as ort

    run = load_trained_run(run_dir)
    policy, env = run.policy, run.env
    obs = np.random.default_rng(seed).normal(size=(num, env.obs_dim)).astype(np.float32) * 3
    with torch.no_grad():
        ref = policy.mean(torch.from_numpy(obs)).numpy()
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    got = sess.run(["action"], {"obs": obs})[0]
    return float(np.abs(got - ref).max())
