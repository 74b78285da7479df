"""Simulation benchmark: ``python -m b2h_robot.sim.bench [--seconds 4] [--rate 60]``.

For every shipped hand model and the two-hand scene: the cost of one lockstep node tick (physics
substeps), the tracking error of a 60 Hz sinusoid command stream that sweeps 80 % of every joint's range
at 0.5 Hz (peak speeds ~3 rad/s), and the cost of an offscreen frame (640 x 480, with and without shadows;
plus the composed demo frame with the arm stick figure).  Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from b2h_robot.sim.scene import MujocoScene

SCENES = (
    "leap_right", "leap_left", "amazinghand_right", "amazinghand_left", "gripper_sts3215", "allegro_right",
    "allegro_left", "shadow_right", "shadow_left", "two_hands",
)  # fmt: skip


def sweep(prof, t_s: float, freq_hz: float = 0.5, frac: float = 0.8) -> np.ndarray:
    mid = (prof.lower_rad + prof.upper_rad) / 2
    amp = frac * (prof.upper_rad - prof.lower_rad) / 2
    q = mid + amp * np.sin(2 * np.pi * freq_hz * t_s + 0.7 * np.arange(prof.n_joints))
    return np.clip(prof.rest_rad + min(1.0, t_s) * (q - prof.rest_rad), prof.lower_rad, prof.upper_rad)


def bench_tracking(name: str, seconds: float, rate: float) -> dict:
    sc = MujocoScene.from_name(name, dt_s=1.0 / rate)
    n = int(seconds * rate)
    dts = []
    for k in range(n):
        t = k / rate
        targets = {h: sweep(sc.hand(h).profile, t) for h in sc.hands}
        t0 = time.perf_counter()
        sc.step(targets)
        dts.append(time.perf_counter() - t0)
    tr = [sc.tracking(h) for h in sc.hands]
    return {
        "scene": name,
        "substeps": sc.substeps,
        "tick_ms_p50": 1e3 * float(np.median(dts)),
        "tick_ms_p99": 1e3 * float(np.percentile(dts, 99)),
        "rms_deg": max(float(np.degrees(t.overall_rms_rad)) for t in tr),
        "max_deg": max(float(np.degrees(t.overall_max_rad)) for t in tr),
    }


def bench_render(frames: int = 10) -> list[tuple[str, float]]:
    from b2h_robot.sim.render import ArmPanel, SceneRenderer, compose_frame

    out = []
    sc = MujocoScene.two_hands()
    for shadows in (False, True):
        r = SceneRenderer(sc, width=640, height=480, shadows=shadows)
        r.render()
        t0 = time.perf_counter()
        for _ in range(frames):
            img = r.render()
        label = f"two_hands 640x480 {'with' if shadows else 'no'} shadows"
        out.append((label, 1e3 * (time.perf_counter() - t0) / frames))
        r.close()
    panel = ArmPanel(480)
    compose_frame(img, np.zeros((6, 3)), np.zeros((2, 16, 3)), panel=panel)
    t0 = time.perf_counter()
    for _ in range(frames):
        compose_frame(img, np.zeros((6, 3)), np.zeros((2, 16, 3)), panel=panel)
    out.append(("arm stick-figure panel + compose", 1e3 * (time.perf_counter() - t0) / frames))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--rate", type=float, default=60.0)
    ap.add_argument("--no-render", action="store_true")
    a = ap.parse_args(argv)
    print("| scene | substeps | tick p50 (ms) | tick p99 (ms) | tracking RMS (deg) | tracking max (deg) |")
    print("|---|---|---|---|---|---|")
    for name in SCENES:
        r = bench_tracking(name, a.seconds, a.rate)
        print(f"| {r['scene']} | {r['substeps']} | {r['tick_ms_p50']:.3f} | {r['tick_ms_p99']:.3f} | "
              f"{r['rms_deg']:.2f} | {r['max_deg']:.2f} |")
    if not a.no_render:
        print("\n| offscreen frame | ms |\n|---|---|")
        for label, ms in bench_render():
            print(f"| {label} | {ms:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
