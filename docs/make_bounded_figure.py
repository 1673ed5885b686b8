"""Make docs/bounded.png: the switching case at |u_i| <= 5 N m, plain clipping vs the saturation-aware layer.

Docs-only script (matplotlib is not a dependency of the package):

    pip install matplotlib
    python docs/make_bounded_figure.py            # writes docs/bounded.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from smr_viz.scenarios import load_scenario

U_MAX = 5.0


def run(saturation: str, u_max: float | None):
    sc = load_scenario("switching-saturated")
    sim = sc.replace(config=sc.config.replace(u_max=u_max, saturation=saturation)).simulator(record_every=10)
    sim.run_until(sc.config.duration)
    return sim.trace(), sim.status, sim.t


def main(out: Path) -> None:
    runs = [
        ("paper, unbounded (peaks ~240 N m)", run("clip", None), "0.55", "-"),
        (f"paper, plain clipping at {U_MAX:g} N m", run("clip", U_MAX), "tab:red", "-"),
        (f"saturation-aware at {U_MAX:g} N m", run("aware", U_MAX), "tab:blue", "-"),
    ]
    fig, (ax_th, ax_xy, ax_u) = plt.subplots(1, 3, figsize=(15, 4.6), gridspec_kw={"width_ratios": [1.25, 1, 1.1]})
    for label, (tr, status, t_end), color, ls in runs:
        note = f" (fell at {t_end:.2f} s)" if status == "fallen" else ""
        ax_th.plot(tr["t"], tr["theta"], color=color, ls=ls, lw=1.4, label=label + note)
        ax_xy.plot(tr["x"], tr["y"], color=color, ls=ls, lw=1.4)
        if status == "fallen":
            ax_xy.plot(tr["x"][-1], tr["y"][-1], "x", color=color, ms=9, mew=2)
        ax_u.plot(tr["t"], tr["u1"], color=color, ls=ls, lw=1.2)
    ax_th.axhline(0.3, color="k", lw=0.7, ls=":")
    ax_th.text(39.5, 0.33, "paper's claim: |theta| ~ 0.3 rad near 3 s", ha="right", fontsize=8)
    ax_th.set(xlabel="t (s)", ylabel="theta (rad)", title="body pitch", ylim=(-1.7, 1.0), xlim=(0, 40))
    ax_th.legend(fontsize=8, loc="lower right")
    sc = load_scenario("switching-saturated")
    ax_xy.plot(sc.initial.x, sc.initial.y, "o", color="k", ms=5)
    ax_xy.annotate(
        "start, psi = 2.5", (sc.initial.x, sc.initial.y), xytext=(6, 6), textcoords="offset points", fontsize=8
    )
    ax_xy.plot(sc.goal.x, sc.goal.y, "*", color="k", ms=10)
    ax_xy.annotate("goal", (sc.goal.x, sc.goal.y), xytext=(6, -12), textcoords="offset points", fontsize=8)
    ax_xy.set(xlabel="x (m)", ylabel="y (m)", title="path (x marks a fall)", aspect="equal")
    ax_u.axhspan(-U_MAX, U_MAX, color="tab:blue", alpha=0.08)
    ax_u.set(xlabel="t (s)", ylabel="u1 (N m)", title=f"wheel input u1 (band: |u1| <= {U_MAX:g})", xlim=(0, 8))
    ax_u.set_ylim(-12, 12)
    fig.suptitle(
        "Switching case P0 = [2.5, -5, 4]: the paper's controller clipped at 5 N m falls; the aware layer arrives"
    )
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent / "bounded.png")
