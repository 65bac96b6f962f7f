# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Design a marker suit
#
# This notebook walks through one design session:
#
# 1. choose the body and its height;
# 2. choose how many markers go on each body part;
# 3. let the optimizer place the markers so that no two shapes look alike;
# 4. look at the result in 3D, with the weakest spots highlighted;
# 5. move a marker by hand and see what it changes;
# 6. check how well the labeler copes with poor captures, compared with a classic symmetric suit;
# 7. save the layout file and the placement sheet for the suit maker.
#
# Run the cells from top to bottom (*Run All*). Every cell checks its own result;
# a red error means something needs a look before going on.

# %% [markdown]
# ## Settings
#
# The run time of the optimizer and the number of simulated frames are kept short here,
# so the notebook finishes in a few minutes. For a real suit use `TIME_LIMIT_S = 300`
# and `FRAMES = 1000`.

# %% tags=["parameters"]
TIME_LIMIT_S = 20        # seconds the optimizer may run
FRAMES = 200             # simulated frames per point of the robustness curves
HEIGHT_MM = 1750.0       # the subject's standing height, mm
SEED = 0                 # the same seed gives the same design
SHORTLIST = 1            # best layouts scored by simulated labeling before one is kept (3 for a real suit)
MIN_SPACING_MM = 40.0    # least distance between two markers, centre to centre
OUT_DIR = "session_output"

# %%
from pathlib import Path

import numpy as np
from IPython.display import Image, display

from body_models.mesh import load_default_body
from body_models.viz import render_body
from layoutopt.baselines import symmetric_layout
from layoutopt.layout_check import check_layout
from layoutopt.design import DEFAULT_PER_GROUP, build_design_problem, design_layout_on_body, layout_from_params
from layoutopt.layout_file import read_layout, write_layout
from layoutopt.plots import plot_robustness
from layoutopt.scoring import robustness_curves
from layoutopt.sheet import make_sheet
from layoutopt.viz import plot_layout_3d, use_notebook_backend

out = Path(OUT_DIR)
out.mkdir(exist_ok=True)
print("3D views:", use_notebook_backend())

# %% [markdown]
# ## 1. The body
#
# The built-in body, scaled to the subject's height. Each colour is one rigid body part
# (a *group*); every group gets its own set of markers. The darker bands around the joints
# are skin that folds, where markers are not put.

# %%
body = load_default_body(HEIGHT_MM)
print(f"body: {body.height_mm:.0f} mm tall, groups: {', '.join(body.group_names)}")
assert abs(body.height_mm - HEIGHT_MM) < 1.0
display(Image(filename=str(render_body(body, out / "body.png", views=("front", "left"), window_size=(900, 640)))))

# %% [markdown]
# ## 2. Markers per group
#
# The usual suit has 48 markers: 4 or 5 per group. Every group needs at least 3.
# Change a number here to try another suit, e.g. `per_group["thigh_l"] = 6`.

# %%
per_group = dict(DEFAULT_PER_GROUP)
for group, count in per_group.items():
    print(f"  {group:<11} {count}")
print("total", sum(per_group.values()))
assert all(count >= 3 for count in per_group.values())

# %% [markdown]
# ## 3. Let the optimizer place the markers
#
# The optimizer moves the markers over the skin until every triangle of markers differs
# clearly from every other one (and from its mirror image), no triangle is close to
# isosceles, and markers stay at least `MIN_SPACING_MM` apart. The number it shows,
# the **margin**, is the smallest such difference in mm: bigger is better.

# %%
from tqdm import tqdm

setup = build_design_problem(body, per_group, min_spacing_mm=MIN_SPACING_MM)
bar = tqdm(total=round(TIME_LIMIT_S), unit="s", desc="designing")


def show_progress(progress):
    seconds = min(int(progress.elapsed_s), bar.total)
    if seconds > bar.n:  # once a second: the best margin so far
        bar.set_postfix(margin=f"{progress.best_margin_mm:.1f} mm", refresh=False)
        bar.update(seconds - bar.n)


scale = {"height": body.height_mm / load_default_body().height_mm}
outcome = design_layout_on_body(body, setup=setup, seed=SEED, time_limit_s=TIME_LIMIT_S,
                                callback=show_progress, body_scale=scale, shortlist=SHORTLIST)
bar.close()
layout = outcome.layout
margins = check_layout(layout)
for key in ("congruence_margin_mm", "mirror_margin_mm", "isosceles_margin_mm", "min_spacing_mm"):
    print(f"  {key:<22} {margins[key]:6.1f} mm")
assert layout.n_markers == sum(per_group.values())
assert margins["congruence_margin_mm"] > 0 and margins["isosceles_margin_mm"] > 0 and margins["min_spacing_mm"] > 0

# %% [markdown]
# ## 4. The layout in 3D
#
# Markers are numbered and coloured by group. The **weakest spots** are drawn as coloured
# triangles: pairs of triangles whose shapes are the closest to each other, and the triangle
# closest to isosceles. Those are where the labeler could mix markers up.
# (In Jupyter with `trame` installed the view turns and zooms with the mouse.)

# %%
worst = [w for w in margins["worst"] if w["kind"] == "congruence"][:2]
worst += [w for w in margins["worst"] if w["kind"] == "isosceles"][:1]
for k, w in enumerate(worst):
    print(f"{k + 1}. {w['kind']}: {' '.join(w['markers'])} ({'/'.join(sorted(set(w['groups'])))}) "
          f"differ by {w['value_mm']:.1f} mm")
assert worst
plotter = plot_layout_3d(body, layout, highlight_pairs=worst, marker_scale=1.5)
plotter.show()

# %% [markdown]
# ## 5. Move one marker by hand
#
# Sometimes a marker has to move, e.g. away from a seam. Here the first marker of the left
# thigh goes 5 % of the thigh length down and turns 10° around the leg; it stays on the skin.
# The margins are then checked again: the change is kept only if they all stay positive.

# %%
name = "LTHI1"
m = layout.names.index(name)
x = outcome.result.x.copy()
x[2 * m] += 0.05              # along the bone, as a fraction of its length
x[2 * m + 1] += np.radians(10)  # around the bone
lower, upper = setup.parameterization.bounds
x = np.clip(x, lower, upper)
moved = layout_from_params(setup, x, settings=layout.settings, body_scale=scale)
moved_margins = check_layout(moved)
shift = np.linalg.norm(moved.surface_point[m] - layout.surface_point[m])
print(f"{name} moved by {shift:.0f} mm on the skin; new place: {moved.descriptions[m]}")
for key in ("congruence_margin_mm", "isosceles_margin_mm", "min_spacing_mm"):
    print(f"  {key:<22} before {margins[key]:6.1f} mm   after {moved_margins[key]:6.1f} mm")
assert shift > 1.0
keep = all(moved_margins[k] > 0 for k in ("congruence_margin_mm", "isosceles_margin_mm", "min_spacing_mm"))
final, final_margins = (moved, moved_margins) if keep else (layout, margins)
print("kept the moved marker" if keep else "went back to the optimizer's place")

# %% [markdown]
# ## 6. How robust is the labeling?
#
# The suit is put on a virtual subject who walks, runs and turns in front of 8 cameras.
# The captures are made worse step by step: more markers lost, more stray points (ghosts),
# more skin sliding over the bone (soft-tissue artifact). The labeling is the **causal**
# one of a live capture: each frame labeled as it arrives, with what came before it and
# nothing after (`online`). Until the causal labeler is installed, each frame is labeled
# on its own, which is stricter still; the title of the plot says which.
# Two baselines go beside the suit: a classic **symmetric** suit (left side a mirror copy
# of the right) and the best of as many **random** suits as the optimizer evaluated.

# %%
from layoutopt.baselines import best_random_params
from layoutopt.scoring import causal_mode_available

CURVE_MODE = "online" if causal_mode_available() else "frame_independent"
baseline = symmetric_layout(final, body)
x_random, _, _ = best_random_params(setup.problem, max(outcome.result.n_evals, 1), rng=SEED)
random_suit = layout_from_params(setup, x_random, settings={"baseline": "random"}, body_scale=scale)
axes = {"dropout": (0.0, 0.2, 0.4), "ghosts": (0, 10, 30), "sta_mm": (2.0, 5.0, 10.0)}
curves = robustness_curves({"optimized": final, "symmetric": baseline, "random": random_suit}, body, axes=axes,
                           frames=FRAMES, seed=SEED, mode=CURVE_MODE)
mode_words = {"online": "causal labeling", "frame_independent": "each frame labeled alone"}[CURVE_MODE]
fig = plot_robustness(curves, out / "curves.png",
                      title=f"optimized suit against symmetric and random suits: {mode_words}, "
                            f"{FRAMES} frames per point, seed {SEED}")
for axis in axes:
    for suit in curves:
        row = curves[suit][axis]
        assert len(row["x"]) == len(axes[axis]) and np.isfinite(row["accuracy"]).all()
        print(f"{suit:<10} {axis:<8} accuracy " + "  ".join(f"{a:.1%}" for a in row["accuracy"]))
assert all(len(line.get_xdata()) == 3 for ax in fig.axes for line in ax.get_lines())
display(Image(filename=str(out / "curves.png")))

# %% [markdown]
# ## 7. Save the layout and the placement sheet
#
# The layout file (YAML) holds everything: where each marker goes, in words and in mm.
# The placement sheet (PDF) is for the suit maker: the body from four sides, a close-up of
# each group, and the table of markers.

# %%
import json
import re

layout_path = write_layout(out / "suit_layout.yaml", final)
assert read_layout(layout_path, body=body) == final, "the saved file does not read back the same"
(out / "curves.json").write_text(json.dumps(curves))
sheet_path = make_sheet(final, body, out / "suit_sheet.pdf", name="suit_layout")
n_pages = len(re.findall(rb"/Type\s*/Page[^s]", sheet_path.read_bytes()))
print(f"saved {layout_path} and {sheet_path} ({n_pages} pages)")
assert n_pages >= 3
first_page = make_sheet(final, body, out / "suit_sheet_page1.png", name="suit_layout", png_pages="first", dpi=90)
display(Image(filename=str(first_page)))
