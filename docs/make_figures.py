"""Draw docs/img/ridge_cases.png: one tank per ridge case, and tanks in and beside a crater,
each labelled with the branch (and pitch) that ``evaluate`` reports for it (so the picture
cannot drift from the code).

    python docs/make_figures.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Polygon, Rectangle

import warp_terrain as wt

TANK_LENGTH, TANK_WIDTH = 5.0, 2.6


def draw_tank(ax, cx: float, cz: float, psi: float) -> None:
    """A tank's footprint (SPEC §1 corners) and an arrow along its heading."""
    a = np.radians(psi)
    f, s = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    c = np.array([cx, cz])
    L, W = TANK_LENGTH, TANK_WIDTH
    corners = [c + L / 2 * f - W / 2 * s, c + L / 2 * f + W / 2 * s,
               c - L / 2 * f + W / 2 * s, c - L / 2 * f - W / 2 * s]  # fmt: skip
    ax.add_patch(Polygon(corners, closed=True, fc="#6b8e23", ec="k", alpha=0.85))
    ax.annotate("", c + 0.45 * L * f, c, arrowprops=dict(arrowstyle="->", lw=1.6))


def evaluate_tanks(scene: wt.Scene, tanks: list) -> wt.Result:
    fleet = dict(
        cx=[t[0] for t in tanks], cz=[t[1] for t in tanks], heading_deg=[t[2] for t in tanks],
        length=TANK_LENGTH, width=TANK_WIDTH, clearance=0.45,
    )  # fmt: skip
    return wt.evaluate(scene, fleet, device="cpu")


def top_view(ax, xlim, zlim, title: str) -> None:
    ax.set_xlim(*xlim)
    ax.set_ylim(zlim[1], zlim[0])  # a true top view with Y up: +z points down the page
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m] (seen from above: +z down the page)")
    ax.set_title(title, fontsize=10)


def ridge_panel(ax) -> None:
    scene = wt.Scene.load("flat_ridge")
    ridge = scene.features[0]
    # four tanks on the +z' side face (face 1, outward normal +Z), one per heading sector,
    # plus two on the top (across: flat; along: rays + settle)
    tanks = [
        (-12.0, 3.2, 180.0, "downhill on the left"),
        (-2.5, 3.2, 0.0, "downhill on the right"),
        (4.0, 3.6, 270.0, "facing into the slope"),
        (12.0, 3.6, 90.0, "facing down the slope"),
        (-7.5, -0.2, 90.0, "on the top, across"),
        (7.5, -0.4, 0.0, "on the top, along"),
    ]
    r = evaluate_tanks(scene, tanks)
    hx, hz = ridge.top_length / 2 + ridge.end_run, ridge.top_width / 2 + ridge.side_run
    ax.add_patch(Rectangle((-hx, -hz), 2 * hx, 2 * hz, fc="#e8dcc2", ec="#8a6d3b"))
    ax.add_patch(
        Rectangle((-ridge.top_length / 2, -ridge.top_width / 2), ridge.top_length,
                  ridge.top_width, fc="#c9b27c", ec="#8a6d3b")
    )  # fmt: skip
    ax.text(16.5, 3.0, "face 1\n(down toward +z)", ha="right", fontsize=8)
    ax.text(16.5, -3.0, "face 2", ha="right", fontsize=8)
    ax.text(16.5, 0.0, "face 3", ha="right", fontsize=8)
    ax.text(-16.5, 0.0, "face 4", ha="left", fontsize=8)
    ax.text(0, 0.2, "top", ha="center", fontsize=8)
    for k, (cx, cz, psi, words) in enumerate(tanks):
        draw_tank(ax, cx, cz, psi)
        label = f"{wt.Branch(r.branch[k]).name}\n{words}"
        ax.text(cx, cz + (3.6 if cz > 1 else -3.6), label, ha="center", va="center", fontsize=8)
    top_view(
        ax,
        (-17, 17),
        (-8, 9),
        "Ridge cases (SPEC §5): the face under the centre and the heading decide",
    )


def crater_panel(ax) -> None:
    scene = wt.Scene.load("flat_crater")
    crater = scene.features[0]
    # centre inside: the crater governs and its table runs; centre outside: the crater does
    # not govern and the tank does not see it (SPEC §6: its bowl is filled back)
    tanks = [
        (-1.0, -1.5, 30.0, "all corners inside"),
        (3.5, 3.0, 0.0, "centre inside, rear inside"),
        (8.0, -1.0, 180.0, "centre outside: not seen,\nlevel although its front\nis over the bowl"),
    ]
    r = evaluate_tanks(scene, tanks)
    ax.add_patch(Circle((crater.cx, crater.cz), crater.radius, fc="#d9c9a3", ec="#8a6d3b"))
    ax.text(crater.cx - 3.0, crater.cz + 3.5, f"crater\ndepth {crater.depth:g} m",
            ha="center", fontsize=8)  # fmt: skip
    offsets = [(0.0, -4.3), (0.0, 3.9), (0.5, -4.6)]
    for k, (cx, cz, psi, words) in enumerate(tanks):
        draw_tank(ax, cx, cz, psi)
        pitch = np.degrees(r.pitch[k])
        label = f"{wt.Branch(r.branch[k]).name}, pitch {pitch:+.1f}°\n{words}"
        dx, dz = offsets[k]
        ax.text(cx + dx, cz + dz, label, ha="center", va="center", fontsize=8)
    top_view(ax, (-9, 13), (-9, 9), "Craters (SPEC §6): only the tanks whose centre is inside")


def main() -> None:
    fig, (left, right) = plt.subplots(1, 2, figsize=(17, 5.6), width_ratios=[34, 22])
    ridge_panel(left)
    crater_panel(right)
    out = Path(__file__).parent / "img" / "ridge_cases.png"
    fig.savefig(out, dpi=100, bbox_inches="tight")
    print("wrote", out)


if __name__ == "__main__":
    main()
