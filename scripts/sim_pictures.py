"""The documentation pictures of the simulated hands: ``python scripts/sim_pictures.py --out docs/img``.

* ``sim_hands_shapes.png``: every shipped hand with an MJCF (rows) driven to the reference human shapes
  ``flat``, ``relaxed``, ``point``, ``fist`` (columns) through the real retargeting pipeline and safety stage
  (:class:`b2h_robot.retarget.HandPipeline`) and the simulated servos: fingers should curl toward the palm,
  the thumb should come across the palm, left should mirror right.
* ``sim_two_hands.png``: the demo picture: the stick figure of the input arms and predicted human hands
  beside the two-hand LEAP scene (left hand pointing, right hand a fist).
* ``sim_tracking.png``: commanded against simulated joint angles of the LEAP hand for a 60 Hz command
  stream (a sweep through the shapes above).
* ``sim_allegro.png``: our Allegro Hand model (``sim/allegro_right.xml``) driven to a flat and a fist human
  hand through the real pipeline, seen from below the palm, and the upper-body robot with the right and the
  left Allegro Hand at its wrists (``sim/upper_body_allegro.xml``), forearms forward, both hands pointing.
* ``sim_shadow.png``: the same for our Shadow Dexterous Hand model (``sim/shadow_right.xml``,
  ``sim/upper_body_shadow.xml``), the flat hand seen from above its back, the fist from below its thumb side.

``--only NAME`` (repeatable) draws just those pictures, e.g. ``--only sim_shadow``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from b2h_robot.sim.scene import MujocoScene

SHAPES = ("flat", "relaxed", "point", "fist")
HANDS = ("leap_right", "leap_left", "amazinghand_right", "amazinghand_left", "gripper_sts3215")


def _human_hands(shape_left: str, shape_right: str) -> np.ndarray:
    from b2h_robot.skeleton.anatomy import named_shape

    return np.stack([named_shape(shape_left, 0), named_shape(shape_right, 1)])


def drive_to(scene: MujocoScene, pipes: dict, hands_aa: np.ndarray, seconds: float = 1.5) -> None:
    """Stream one human pose through each hand's pipeline at the scene's tick rate until it settles."""
    t = scene.time_s
    for _ in range(int(round(seconds / scene.dt_s))):
        t += scene.dt_s
        scene.step({name: p.step(hands_aa, t).q_rad for name, p in pipes.items()}, t_s=t)


def shapes_grid(out: Path, size: tuple[int, int] = (240, 180), shadows: bool = True) -> Path:
    from b2h_robot.retarget import HandPipeline
    from b2h_robot.sim.render import SceneRenderer, save_png

    rows = []
    for hand in HANDS:
        sc = MujocoScene.for_hand(hand)
        pipes = {hand: HandPipeline(hand)}
        r = SceneRenderer(sc, width=size[0], height=size[1], shadows=shadows)
        row = []
        for shape in SHAPES:
            drive_to(sc, pipes, _human_hands(shape, shape))
            row.append(_label(r.render(), f"{hand}: {shape}"))
        r.close()
        rows.append(np.hstack(row))
    return save_png(out, np.vstack(rows))


def _label(img: np.ndarray, text: str) -> np.ndarray:
    """Burn a small caption into the top-left corner (matplotlib text on the image)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = img.shape[:2]
    fig = Figure(figsize=(w / 100, h / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(img)
    ax.axis("off")
    ax.text(4, 4, text, fontsize=7, va="top", ha="left", color="black",
            bbox={"facecolor": "white", "alpha": 0.7, "pad": 1.5, "lw": 0})
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def two_hands_picture(out: Path, size: tuple[int, int] = (640, 480), shadows: bool = True) -> Path:
    from b2h_robot.retarget import HandPipeline
    from b2h_robot.sim.render import ArmPanel, SceneRenderer, compose_frame, save_png
    from b2h_robot.skeleton.rotations import axis_rotation, matrix_to_aa

    sc = MujocoScene.two_hands()
    pipes = {n: HandPipeline(n) for n in sc.hands}
    hands = _human_hands("point", "fist")
    drive_to(sc, pipes, hands)
    # arms: upper arms down along the body, forearms forward (the pose of the scene's robot)
    arms = np.zeros((6, 3))
    for side, sgn in ((0, 1.0), (1, -1.0)):
        arms[2 + side] = matrix_to_aa(axis_rotation("z", np.array(-sgn * np.radians(75.0))))
        arms[4 + side] = matrix_to_aa(axis_rotation("y", np.array(-sgn * np.radians(80.0))))
    r = SceneRenderer(sc, width=size[0], height=size[1], shadows=shadows)
    img = compose_frame(r.render(), arms, hands, label="left: point, right: fist", panel=ArmPanel(size[1]))
    r.close()
    return save_png(out, img)


def tracking_picture(out: Path) -> Path:
    from b2h_robot.retarget import HandPipeline
    from b2h_robot.sim.plots import plot_tracking

    sc = MujocoScene.for_hand("leap_right", dt_s=1 / 60)
    pipes = {"leap_right": HandPipeline("leap_right")}
    for shape in ("relaxed", "fist", "point", "flat", "fist", "relaxed"):
        drive_to(sc, pipes, _human_hands(shape, shape), seconds=0.8)
    return plot_tracking(
        sc.hand("leap_right").log,
        out,
        joints=["index_mcp", "index_pip", "middle_mcp", "thumb_cmc", "thumb_mcp"],
        title="LEAP right, 60 Hz: retargeted shape commands vs simulated",
    )


#: free-camera (azimuth, elevation) in degrees of the flat and the fist panel: elevation > 0 looks from below
FROM_BELOW = ((240.0, 30.0), (240.0, 30.0))


def hand_model_picture(
    out: Path,
    hand: str,
    upper_body_hand: str,
    size: tuple[int, int] = (300, 260),
    shadows: bool = True,
    views: tuple[tuple[float, float], tuple[float, float]] = FROM_BELOW,
) -> Path:
    """``hand`` (a profile with its own MJCF) flat and fist (free camera at ``views``), and the upper body with it
    (``upper_body?hand=upper_body_hand``), every hand at its wrists pointing."""
    from b2h_robot.retarget import HandPipeline
    from b2h_robot.sim.render import SceneRenderer, save_png
    from b2h_robot.sim.upper_body import ArmRetarget
    from b2h_robot.skeleton.rotations import axis_rotation, matrix_to_aa

    sc = MujocoScene.for_hand(hand)
    pipes = {hand: HandPipeline(hand)}
    # no shadows here: seen from below, the shadow pass washes the picture out with the floor's back face
    r = SceneRenderer(sc, width=size[0], height=size[1], shadows=False)
    cam = r.free_camera
    d0 = cam.distance
    panels = []
    for shape, (azimuth, elevation) in zip(("flat", "fist"), views, strict=True):
        cam.azimuth, cam.elevation = azimuth, elevation  # elevation > 0: from below the palm (it hangs palm down)
        cam.distance = d0 * (1.15 if elevation > 0 else 1.0)  # from below, the camera stays above the floor
        drive_to(sc, pipes, _human_hands(shape, shape))
        panels.append(_label(r.render(), f"{hand}: {shape}"))
    r.close()
    ub = MujocoScene.upper_body(upper_body_hand)
    arms = np.zeros((6, 3))  # upper arms down along the body, forearms forward (as in the two-hand picture)
    for side, sgn in ((0, 1.0), (1, -1.0)):
        arms[2 + side] = matrix_to_aa(axis_rotation("z", np.array(-sgn * np.radians(75.0))))
        arms[4 + side] = matrix_to_aa(axis_rotation("y", np.array(-sgn * np.radians(80.0))))
    q_arms = ArmRetarget()(arms, np.zeros((2, 3)))
    ub.set_arm_pose(q_arms)
    ub_pipes = {h: HandPipeline(h) for h in ub.hands}
    t = 0.0
    for _ in range(90):
        t += ub.dt_s
        q = {h: p.step(_human_hands("point", "point"), t).q_rad for h, p in ub_pipes.items()}
        ub.step(q, t_s=t, arms_rad=q_arms)
    r = SceneRenderer(ub, width=size[0], height=size[1], camera="hands", shadows=shadows)
    panels.append(_label(r.render(), f"upper_body?hand={upper_body_hand}: point"))
    r.close()
    return save_png(out, np.hstack(panels))


#: picture name -> how to draw it into a folder (with or without shadows)
PICTURES = {
    "sim_hands_shapes": lambda d, sh: shapes_grid(d / "sim_hands_shapes.png", shadows=sh),
    "sim_two_hands": lambda d, sh: two_hands_picture(d / "sim_two_hands.png", shadows=sh),
    "sim_tracking": lambda d, sh: tracking_picture(d / "sim_tracking.png"),
    "sim_allegro": lambda d, sh: hand_model_picture(d / "sim_allegro.png", "allegro_right", "allegro", shadows=sh),
    # flat from above the back of the hand (all five fingers and the thumb's 45 deg rest direction), fist from
    # below its thumb side (the curled fingers under the palm)
    "sim_shadow": lambda d, sh: hand_model_picture(
        d / "sim_shadow.png", "shadow_right", "shadow", shadows=sh, views=((150.0, -35.0), (120.0, 20.0))
    ),
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    ap.add_argument("--no-shadows", action="store_true", help="faster rendering without the key light's shadow")
    ap.add_argument("--only", choices=sorted(PICTURES), action="append", help="draw only these pictures")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    for name in a.only or PICTURES:
        print(f"wrote {PICTURES[name](a.out, not a.no_shadows)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
