"""Draw docs/img/ridge_cases.png: one tank per ridge case, labelled with the branch that
``evaluate`` reports for it (so the picture cannot drift from the code).

    python docs/make_figures.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon, Rectangle

import warp_terrain as wt


def main() -> None:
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
    fleet = dict(
        cx=[t[0] for t in tanks], cz=[t[1] for t in tanks], heading_deg=[t[2] for t in tanks],
        length=5.0, width=2.6, clearance=0.45,
    )  # fmt: skip
    r = wt.evaluate(scene, fleet, device="cpu")

    fig, ax = plt.subplots(figsize=(11, 5.2))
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
        a = np.radians(psi)
        f, s = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        c = np.array([cx, cz])
        L, W = 5.0, 2.6
        corners = [c + L / 2 * f - W / 2 * s, c + L / 2 * f + W / 2 * s,
                   c - L / 2 * f + W / 2 * s, c - L / 2 * f - W / 2 * s]  # fmt: skip
        ax.add_patch(Polygon(corners, closed=True, fc="#6b8e23", ec="k", alpha=0.85))
        ax.annotate("", c + 0.45 * L * f, c, arrowprops=dict(arrowstyle="->", lw=1.6))
        label = f"{wt.Branch(r.branch[k]).name}\n{words}"
        ax.text(cx, cz + (3.6 if cz > 1 else -3.6), label, ha="center", va="center", fontsize=8)
    ax.set_xlim(-17, 17)
    ax.set_ylim(9, -8)  # a true top view with Y up: +z points down the page
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m] (seen from above: +z down the page)")
    ax.set_title("Ridge cases (SPEC §5): the face under the centre and the heading decide")
    out = Path(__file__).parent / "img" / "ridge_cases.png"
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print("wrote", out)


if __name__ == "__main__":
    main()
