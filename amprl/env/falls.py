"""Which contacts end an episode: a character geom of a fall body touching a ground geom (early termination),
and which clips are contact-rich (their own non-foot bodies go into the floor, e.g. roll: under
``env.early_termination: auto`` an episode started in one may touch the ground while that clip lasts)."""

from __future__ import annotations

import numpy as np

CONTACT_RICH_DEPTH = 0.01  # m: a clip whose non-foot bodies go this deep into the floor …
CONTACT_RICH_FRACTION = 0.02  # … in at least this fraction of its frames is contact-rich (e.g. roll)


def fall_rules(character, model, ground_geoms, fall_contact_bodies: list[str] | None,
               motion_lib) -> tuple[np.ndarray, np.ndarray]:
    """(``fall_pair[g1, g2]``: a contact between these two geoms is a fall, either order; per clip: contact-rich).
    The fall bodies are ``fall_contact_bodies`` or, by default, every body but the character's feet."""
    c, m = character, model
    if fall_contact_bodies is None:
        fall_ids = [b for b in range(1, c.model.nbody) if b not in set(c.contact_body_ids.tolist())]
    else:
        fall_ids = c._body_ids(fall_contact_bodies).tolist()
    fall_geom = np.isin(m.geom_bodyid, fall_ids)
    ground_geom = np.zeros(m.ngeom, dtype=bool)
    ground_geom[ground_geoms] = True
    fall_pair = (fall_geom[:, None] & ground_geom[None, :]) | (ground_geom[:, None] & fall_geom[None, :])
    contact_rich = np.array([
        bool((c.geom_lowest_z(mo.qpos, fall_ids).min(axis=1) < -CONTACT_RICH_DEPTH).mean() >= CONTACT_RICH_FRACTION)
        for mo in motion_lib.motions])
    return fall_pair, contact_rich
