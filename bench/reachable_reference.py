"""How much of the reference the character cannot reach, and whether a discriminator can tell from that alone.

    python bench/reachable_reference.py [--clips walk jog run spinkick backflip roll] [--samples 16384]

For each fixture clip, reference transitions (Φ(s), Φ(s′)) are sampled as the discriminator's
reference batches are (`MotionLibrary.amp_obs`), once from the clip's poses as they are and once
from the same frames with every joint angle clamped into the character's range (the pose RSI puts
the character in). Reported per clip:

* the fraction of sampled frames with any joint outside its range, and the worst excess (degrees);
* ``separable``: held-out accuracy of a discriminator-shaped classifier (the AMP normaliser, an MLP,
  the LSGAN loss with the same gradient penalty) trained to tell the raw reference from the clamped
  one. 0.5 means the two are indistinguishable; near 1 means D can separate the reference from every
  pose the character can reach on those features alone;
* ``grad_share_violating``: the share of that classifier's input-gradient norm that falls on the
  features of the joints that leave their range.

Prints one JSON object per clip and a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def clip_path(clip: str) -> Path:
    root = Path(os.environ.get("AMPRL_FIXTURES", REPO.parent / "shared" / "fixtures"))
    return root / "deepmimic" / "motions" / f"humanoid3d_{clip}.txt"


def reference_pair(lib, n: int, num_steps: int, dt: float, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(raw amp_obs, clamped amp_obs, per-dof out-of-range mask of the sampled frames)."""
    from amprl.features import amp_features
    from amprl.state import state_from_qpos_qvel

    c = lib.character
    ids = lib.sample_motions(n, rng)
    times = lib.sample_times(ids, rng, tail=(num_steps - 1) * dt)
    t = (times[:, None] + np.arange(num_steps)[None] * dt).reshape(-1)
    qpos, qvel = lib.qpos_qvel(np.repeat(ids, num_steps), t)
    dofs = qpos[:, 7 : 7 + c.num_dof]
    clamped = qpos.copy()
    clamped[:, 7 : 7 + c.num_dof] = np.clip(dofs, c.dof_low, c.dof_high)
    raw = amp_features(c, state_from_qpos_qvel(c, qpos, qvel)).reshape(n, -1)
    rch = amp_features(c, state_from_qpos_qvel(c, clamped, qvel)).reshape(n, -1)
    outside = (dofs < c.dof_low) | (dofs > c.dof_high)
    excess = np.maximum(c.dof_low - dofs, dofs - c.dof_high).clip(min=0)
    return raw.astype(np.float32), rch.astype(np.float32), np.rad2deg(excess), outside


def rotation_feature_indices(c, dofs) -> list[int]:
    """Φ slots (of one state) holding the rotation of the joints of ``dofs`` (amprl/features.py's layout:
    13 root numbers, then 6 per spherical joint, then one per hinge)."""
    out: set[int] = set()
    S = len(c.spherical_dofs)
    for d in dofs:
        rows = np.flatnonzero((c.spherical_dofs == d).any(1))
        if len(rows):
            out.update(range(13 + 6 * rows[0], 13 + 6 * rows[0] + 6))
        else:
            out.add(13 + 6 * S + int(np.flatnonzero(c.hinge_dofs == d)[0]))
    return sorted(out)


def separability(raw: np.ndarray, rch: np.ndarray, steps: int, seed: int = 0) -> tuple[float, np.ndarray]:
    """Held-out accuracy of an LSGAN + GP classifier raw (+1) vs clamped (−1), and its mean |∂D/∂z| per input."""
    from amprl.algo.amp import update_discriminator
    from amprl.config import AmpConfig
    from amprl.nn.models import Discriminator

    torch.manual_seed(seed)
    n = len(raw)
    split = int(0.8 * n)
    x_r, x_c = torch.from_numpy(raw), torch.from_numpy(rch)
    cfg = AmpConfig(hidden=[256, 128], learning_rate=1e-4)
    disc = Discriminator(raw.shape[1], hidden=cfg.hidden)
    disc.amp_norm.update(torch.cat([x_r[:split], x_c[:split]]))
    opt = torch.optim.Adam(disc.parameters(), lr=cfg.learning_rate)
    g = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        i = torch.randint(0, split, (256,), generator=g)
        j = torch.randint(0, split, (256,), generator=g)
        update_discriminator(disc, opt, [x_r[i]], [x_c[j]], cfg)
    with torch.no_grad():
        acc = 0.5 * ((disc(x_r[split:]) > 0).float().mean() + (disc(x_c[split:]) < 0).float().mean()).item()
    z = disc.amp_norm(x_r[split:]).detach().requires_grad_(True)
    disc.forward_normalized(z).sum().backward()
    return acc, z.grad.abs().mean(0).numpy()


def main() -> int:
    from amprl.character import load_character
    from amprl.config import Config
    from amprl.motion.library import MotionLibrary

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", nargs="+", default=["walk", "jog", "run", "spinkick", "backflip", "roll"])
    ap.add_argument("--samples", type=int, default=16384)
    ap.add_argument("--steps", type=int, default=600, help="classifier updates")
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg = Config()
    c = load_character()
    dt = 1.0 / cfg.env.control_hz
    rows = []
    for clip in a.clips:
        lib = MotionLibrary.from_paths([clip_path(clip)], character=c)
        raw, rch, excess, outside = reference_pair(lib, a.samples, cfg.env.num_amp_obs_steps, dt, np.random.default_rng(0))
        acc, grad = separability(raw, rch, a.steps)
        # features of the joints that leave their range (rotation slots), over both steps
        bad_dofs = np.flatnonzero(outside.any(0))
        slices = rotation_feature_indices(c, bad_dofs)
        per_step = len(grad) // cfg.env.num_amp_obs_steps
        idx = np.array([k + s * per_step for s in range(cfg.env.num_amp_obs_steps) for k in slices], dtype=int)
        share = float(np.linalg.norm(grad[idx]) / max(np.linalg.norm(grad), 1e-12)) if len(idx) else 0.0
        row = {"clip": clip, "frames_outside_fraction": float(outside.any(1).mean()),
               "worst_excess_deg": float(excess.max()), "separable": round(acc, 4),
               "violating_dofs": [c.dof_names[i] for i in bad_dofs], "grad_share_violating": round(share, 3),
               "violating_feature_fraction": round(len(idx) / len(grad), 3)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    print("\n| clip | frames with a joint out of range | worst excess (°) | raw vs clamped: classifier accuracy | "
          "share of ∂D/∂input on the violating joints' features (their share of the inputs) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['clip']} | {100 * r['frames_outside_fraction']:.0f} % | {r['worst_excess_deg']:.1f} | {r['separable']:.3f} | "
              f"{r['grad_share_violating']:.2f} ({r['violating_feature_fraction']:.2f}) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
