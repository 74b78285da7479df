"""Optional MuJoCo Menagerie models from a local copy (nothing is downloaded).

A Menagerie checkout is found, in this order, at an explicit path, ``$MENAGERIE_ROOT``, or the usual cache
folders (``~/.cache/mujoco_menagerie``, ``~/.cache/robot_descriptions/mujoco_menagerie``).  Each hand profile
maps to a Menagerie model file and a joint-name map (profile joint name -> Menagerie joint name); the map is
checked when the model is loaded (:func:`b2h_robot.sim.scene.bind_hand`).
"""

from __future__ import annotations

import os
from pathlib import Path

from b2h_robot.profiles import HandProfile

#: profile name -> (file inside the Menagerie checkout, profile joint -> Menagerie joint)
_LEAP_MAP = {
    "index_abd": "if_rot", "index_mcp": "if_mcp", "index_pip": "if_pip", "index_dip": "if_dip",
    "middle_abd": "mf_rot", "middle_mcp": "mf_mcp", "middle_pip": "mf_pip", "middle_dip": "mf_dip",
    "ring_abd": "rf_rot", "ring_mcp": "rf_mcp", "ring_pip": "rf_pip", "ring_dip": "rf_dip",
    "thumb_cmc": "th_cmc", "thumb_abd": "th_axl", "thumb_mcp": "th_mcp", "thumb_ip": "th_ipl",
}  # fmt: skip
MENAGERIE_MODELS: dict[str, tuple[str, dict[str, str]]] = {
    "leap_right": ("leap_hand/right_hand.xml", _LEAP_MAP),
    "leap_left": ("leap_hand/left_hand.xml", _LEAP_MAP),
}


def find_menagerie_root(explicit: str | Path | None = None) -> Path | None:
    """The local Menagerie checkout, or None when there is none."""
    cands: list[Path] = []
    if explicit is not None:
        p = Path(explicit).expanduser()
        if not p.is_dir():
            raise FileNotFoundError(f"menagerie_root={str(p)!r} is not a folder")
        return p
    if os.environ.get("MENAGERIE_ROOT"):
        p = Path(os.environ["MENAGERIE_ROOT"]).expanduser()
        if not p.is_dir():
            raise FileNotFoundError(f"MENAGERIE_ROOT={str(p)!r} is not a folder")
        return p
    home = Path.home()
    cands += [home / ".cache" / "mujoco_menagerie", home / ".cache" / "robot_descriptions" / "mujoco_menagerie"]
    for c in cands:
        if c.is_dir():
            return c
    return None


def menagerie_model(profile: HandProfile, root: str | Path | None = None) -> tuple[Path, dict[str, str]]:
    """Path of the profile's Menagerie model and its joint-name map (identity where the names agree)."""
    base = find_menagerie_root(root)
    if base is None:
        raise FileNotFoundError(
            "no local MuJoCo Menagerie found: set MENAGERIE_ROOT to a mujoco_menagerie checkout "
            "(nothing is downloaded)"
        )
    if profile.name in MENAGERIE_MODELS:
        rel, jmap = MENAGERIE_MODELS[profile.name]
    elif profile.sim.menagerie:
        rel, jmap = profile.sim.menagerie, {j: j for j in profile.joint_names}
    else:
        known = sorted(set(MENAGERIE_MODELS) | {"(profiles with sim.menagerie)"})
        raise ValueError(f"hand {profile.name!r} has no Menagerie model; known: {known}")
    path = base / rel
    if not path.is_file():
        raise FileNotFoundError(f"Menagerie model for {profile.name!r} not found: {path}")
    return path, dict(jmap)
