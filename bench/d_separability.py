"""How well can a discriminator tell a clip from the same clip performed by the character? And on which features?

    python bench/d_separability.py [--clip walk] [--seconds 10] [--starts 8] [--steps 3000] [--out FILE.json]

The "performance" is the PD playback of ``amprl motions playback`` (amprl/motion/playback.py: root held on the
clip, each control step at the target that reaches the clip's pose): on walk it is within about a millimetre of
the clip, closer than any policy gets. Its (s, s') pairs are Φ of the simulated states; the reference pairs are Φ
of the clip at the same instants. A discriminator of the run's shape (amprl/nn/models.py, 1024-512) is trained to
separate them with AMP's loss (LSGAN, gradient penalty 10 on the reference, the defaults' regularisation) and
Adam, on the playbacks from some start phases, and its accuracy is measured on the others (held out). Then the
same with each group of Φ's features replaced by the clip's own values (the group made uninformative): the groups
whose removal brings the held-out accuracy down are what D reads. The control: the reference against itself
shifted by a few milliseconds (accuracy near 0.5 means D finds nothing).

If D separates the millimetre-close playback well, its style reward saturates for any policy the character can
produce, and what it reads says why.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import mujoco
import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from amprl.character import load_character  # noqa: E402
from amprl.config import AmpConfig  # noqa: E402
from amprl.features import amp_features  # noqa: E402
from amprl.motion.playback import pd_playback  # noqa: E402
from amprl.motion.sources import load_spec  # noqa: E402
from amprl.state import state_from_mjdata  # noqa: E402


def feature_groups(c) -> dict[str, slice]:
    s, h, d, k = len(c.spherical_dofs), len(c.hinge_dofs), c.num_dof, len(c.key_body_ids)
    sizes = [("root height", 1), ("root rotation", 6), ("root linear velocity", 3), ("root angular velocity", 3),
             ("joint rotations", 6 * s + h), ("joint velocities", d), ("key body positions", 3 * k)]
    out, at = {}, 0
    for name, n in sizes:
        out[name] = slice(at, at + n)
        at += n
    return out


def sim_features(c, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    datas = []
    for q, v in zip(qpos, qvel):
        d = mujoco.MjData(c.model)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(c.model, d)
        datas.append(d)
    return amp_features(c, state_from_mjdata(c, datas)).astype(np.float32)


def pairs(phi: np.ndarray) -> np.ndarray:
    return np.concatenate([phi[:-1], phi[1:]], axis=1)


def collect(c, motion, seconds: float, starts: int, lead: int, shift: float, velocities: str):
    """Per start phase: (playback pairs, reference pairs at the same instants, reference pairs ``shift`` later).
    ``velocities``: ``state`` (Φ's joint velocities are the state's: the simulator's, and the clip's own
    estimate) or ``difference`` (both sides' joint velocities the joint-angle change over the last control step)."""
    out = []
    for k in range(starts):
        t0 = motion.length * k / starts
        r = pd_playback(c, motion, seconds=seconds, lead_iterations=lead, start=t0, record=True)
        sides = []
        for q, v in ((r["qpos"], r["qvel"]), motion.qpos_qvel_at(r["times"]), motion.qpos_qvel_at(r["times"] + shift)):
            q, v = q.copy(), v.copy()
            if velocities == "difference":
                v[1:, 6:] = np.diff(q[:, 7:], axis=0) / np.diff(r["times"])[:, None]
                q, v = q[1:], v[1:]
            sides.append(pairs(sim_features(c, q, v)))
        out.append(tuple(sides))
    return out


def held_out_accuracy(ref_tr, pol_tr, ref_te, pol_te, steps: int, seed: int, loss: str = "lsgan",
                      rewards: dict | None = None) -> float:
    """Train D (the run's shape and loss) on the training pairs; its balanced accuracy on the held-out ones.
    ``rewards``: filled with the style reward D gives the held-out policy pairs (its share at 0, mean, sd)."""
    from amprl.algo.amp import disc_loss, style_reward_of_output
    from amprl.nn.models import Discriminator

    torch.manual_seed(seed)
    cfg = AmpConfig(loss=loss)
    disc = Discriminator(ref_tr.shape[1], tuple(cfg.hidden))
    disc.amp_norm.update(torch.from_numpy(np.concatenate([ref_tr, pol_tr])))
    opt = torch.optim.Adam(disc.net.parameters(), lr=1e-4)
    rng = np.random.default_rng(seed)
    ref_t, pol_t = torch.from_numpy(ref_tr), torch.from_numpy(pol_tr)
    for _ in range(steps):
        i, j = rng.integers(len(ref_t), size=256), rng.integers(len(pol_t), size=256)
        loss, _ = disc_loss(disc, ref_t[i], pol_t[j], cfg)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        d_ref, d_pol = disc(torch.from_numpy(ref_te)), disc(torch.from_numpy(pol_te))
    if rewards is not None:
        r = style_reward_of_output(d_pol, cfg).numpy()
        rewards.update(zero_share=float((r <= 1e-6).mean()), mean=float(r.mean()), sd=float(r.std()),
                       reference_mean=float(style_reward_of_output(d_ref, cfg).numpy().mean()))
    return float(0.5 * ((d_ref > 0).float().mean() + (d_pol < 0).float().mean()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clip", default="walk", help="a DeepMimic humanoid3d clip of the fixtures")
    ap.add_argument("--seconds", type=float, default=10.0, help="playback length from each start phase")
    ap.add_argument("--starts", type=int, default=8, help="start phases (a quarter of them are held out)")
    ap.add_argument("--steps", type=int, default=3000, help="D training steps per measurement")
    ap.add_argument("--lead-iterations", type=int, default=20)
    ap.add_argument("--velocities", choices=["state", "difference"], default="state",
                    help="Φ's joint velocities: the states' own, or both sides' finite differences over a control step")
    ap.add_argument("--loss", choices=["lsgan", "bce"], default="lsgan", help="D's loss (and its style reward)")
    ap.add_argument("--no-groups", action="store_true", help="skip the per-group measurements")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    torch.set_num_threads(1)
    fixtures = Path(os.environ.get("AMPRL_FIXTURES", REPO.parent / "shared" / "fixtures"))
    c = load_character()
    motion = load_spec(str(fixtures / "deepmimic" / "motions" / f"humanoid3d_{a.clip}.txt"), c)
    data = collect(c, motion, a.seconds, a.starts, a.lead_iterations, shift=1.0 / 240, velocities=a.velocities)
    test = max(1, a.starts // 4)
    cat = lambda parts, i: np.concatenate([p[i] for p in parts])  # noqa: E731
    tr, te = data[:-test], data[-test:]
    sim_tr, ref_tr, later_tr, sim_te, ref_te, later_te = (cat(tr, 0), cat(tr, 1), cat(tr, 2), cat(te, 0), cat(te, 1),
                                                          cat(te, 2))
    gap = np.abs(sim_tr - ref_tr).mean(axis=0)
    groups = feature_groups(c)
    result = {"clip": a.clip, "velocities": a.velocities, "loss": a.loss, "pairs_train": len(sim_tr), "pairs_test": len(sim_te), "steps": a.steps,
              "mean_abs_difference": {g: float(gap[s].mean()) for g, s in groups.items()}}
    result["control_reference_vs_itself_shifted"] = held_out_accuracy(ref_tr, later_tr, ref_te, later_te, a.steps, 0,
                                                                      a.loss)
    result["playback_style_reward"] = {}
    result["reference_vs_playback"] = held_out_accuracy(ref_tr, sim_tr, ref_te, sim_te, a.steps, 0, a.loss,
                                                        result["playback_style_reward"])
    print(json.dumps({k: v for k, v in result.items() if k != "mean_abs_difference"}), flush=True)
    result["without_group"] = {}
    groups = {} if a.no_groups else groups
    dim = sim_tr.shape[1] // 2
    for g, s in groups.items():
        cols = np.r_[np.arange(s.start, s.stop), dim + np.arange(s.start, s.stop)]
        strip = lambda sim, ref: np.where(np.isin(np.arange(sim.shape[1]), cols), ref, sim)  # noqa: E731
        acc = held_out_accuracy(ref_tr, strip(sim_tr, ref_tr), ref_te, strip(sim_te, ref_te), a.steps, 0, a.loss)
        result["without_group"][g] = acc
        print(f"  without {g}: {acc:.3f}", flush=True)
    text = json.dumps(result, indent=1)
    print(text)
    if a.out:
        a.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
