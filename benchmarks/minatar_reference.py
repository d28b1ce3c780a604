"""The MinAtar paper's DQN curves, digitised from the two figures of a MinAtar checkout.

kenjyoung/MinAtar's README shows the paper's results as two GIF images: ``img/learning_curves.gif``
(the 100-episode moving average of the training returns against frames, mean of 30 runs,
with a shaded band) and ``img/sensitivity_curves.gif`` (the mean of each run's final 100
episodes against log2 of the step size). Neither this repository nor MinAtar's PyPI package
holds them (MinAtar is GPL-3.0): pass a checkout with ``--minatar`` (``git clone
https://github.com/kenjyoung/MinAtar``; a bare git directory works too, read at ``HEAD``).
The script writes ``learning_curves.csv``, ``sensitivity.csv`` and ``README.md`` (the method,
the fits' residuals, the checks and the source commit) into ``--out``.

How a figure is read (numpy and Pillow only; ``METHOD`` below says it for the README):

1. The axes: each panel is a box of dark lines, found as long runs of dark pixels, ordered
   top row first, left to right (Seaquest, Breakout; Asterix, Freeway, Space Invaders).
2. The scales: the tick marks outside each box are short dark runs beside its bottom and
   left spines; their intensity-weighted centres are fitted against the labels printed
   beside them (``*_TICKS``, typed from the figures; a panel whose tick count differs is
   refused) by least squares, pixel = a + b * label. The largest residual is reported, and
   the same ticks are fitted against the other scale (log(frames); the step size 2^label
   itself) to show which one the axis is.
3. The colour: the DQN line is the frequent saturated colour inside the panels nearest in
   hue to the legend's first patch. A pixel belongs to the DQN drawing when its colour lies
   on the straight line from white to the line's colour (within ~5.7 degrees): its position
   t along it is 1 on the line and 0.2 in the shaded band (alpha 0.2 over white).
4. The curve: in each pixel column, the run of DQN pixels holding the most line pixels
   (t >= 0.5) gives the line's centre (weighted by t) and the drawn extent (the run's two
   ends, antialiased end pixels counted as fractions). Where the shade does not show past
   the line, the band is narrower than the line and the extent is the line's own: an upper
   bound on the band (``shade_visible`` is 0 there). A run beside another curve's colour
   that is thinner than the DQN line around it was partly drawn over and is left out; left
   out columns are bridged by their neighbours.
5. The sensitivity figure's values sit at integer log2 step sizes, where straight segments
   meet: each segment's centre and extent are fitted by a straight line over the middle 60%
   of its columns, and a vertex is the mean of the two segments meeting there
   (``segments_disagree_by`` says how far apart they were).

``check`` tests the reading against what a reader can verify: at 5M frames a learning curve
is the mean of the final 100 episodes of its runs, so it must equal one point of the
sensitivity figure (the game's best step size, if the learning curves show each game's best),
within the two readings' drawn half-widths; and the DQN line at 500k and 1M frames where it
can be read off the figure by hand (``KNOWN_READINGS``).

    python benchmarks/minatar_reference.py --minatar MinAtar
"""

from __future__ import annotations

import argparse
import colorsys
import csv
import hashlib
import io
import math
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE.parent / "docs" / "experiments" / "minatar-reference"
FIGURES = {"learning": "img/learning_curves.gif", "sensitivity": "img/sensitivity_curves.gif"}
#: The panels in reading order (top row, then bottom row, each left to right), as titled.
GAMES = ("seaquest", "breakout", "asterix", "freeway", "space_invaders")
#: The tick labels printed on each panel, (x labels, y labels), typed from the figures.
LEARNING_TICKS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "seaquest": ((0, 1, 2, 3, 4, 5), (0, 5, 10, 15, 20)),
    "breakout": ((0, 1, 2, 3, 4, 5), (0, 5, 10, 15)),
    "asterix": ((0, 1, 2, 3, 4, 5), (0, 5, 10, 15, 20)),
    "freeway": ((0, 1, 2, 3, 4, 5), (0, 10, 20, 30, 40, 50)),
    "space_invaders": ((0, 1, 2, 3, 4, 5), (0, 50, 100, 150, 200)),
}
LEARNING_X_UNIT = 1_000_000  # "frames (in millions)"
SENSITIVITY_TICKS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "seaquest": ((-13, -12, -11, -10, -9), (0, 5, 10, 15, 20)),
    "breakout": ((-12, -10, -8), (5, 10, 15)),
    "asterix": ((-13, -12, -11, -10, -9, -8), (0, 5, 10, 15, 20)),
    "freeway": ((-12, -10, -8), (0, 10, 20, 30, 40, 50)),
    "space_invaders": ((-13, -12, -11, -10, -9), (0, 50, 100, 150)),
}
#: The figure of the paper's first version (arXiv v1), which MinAtar's README showed until
#: 87c2bc8 replaced it with the two figures above: DQN's learning curves (beside its
#: ablations and actor-critic) at ``examples/dqn.py``'s one step size, 2.5e-4 (2^-11.97).
#: Read from the checkout's history, at the commit that added it.
FIRST_VERSION = ("3d3e816", "img/results.gif")
FIRST_VERSION_TICKS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "seaquest": ((0, 1, 2, 3, 4, 5), (0, 5, 10, 15, 20)),
    "breakout": ((0, 1, 2, 3, 4, 5), (0, 2, 4, 6, 8, 10)),
    "asterix": ((0, 1, 2, 3, 4, 5), (0, 5, 10, 15)),
    "freeway": ((0, 1, 2, 3, 4, 5), (0, 10, 20, 30, 40, 50)),
    "space_invaders": ((0, 1, 2, 3, 4, 5), (0, 50, 100, 150)),
}
#: The first version's end: its last reading at or after this many frames (the DQN line lies
#: under "DQN without target" at 5M in three panels).
FIRST_VERSION_END = 4_500_000
FRAME_GRID = np.arange(10_000, 5_000_001, 10_000)  # the learning curves' rows
REPORTED_FRAMES = (100_000, 250_000, 500_000, 1_000_000, 2_000_000, 5_000_000)
PRESET_LOG2_STEP = -12  # presets.MINATAR's 2.5e-4 = 2^-11.97, the sweep's 2^-12
WHITE = np.array([255.0, 255.0, 255.0])
DARK = 128  # a spine or tick pixel: every channel below this
MIN_COS = 0.995  # a DQN pixel: within ~5.7 degrees of the white-to-line direction
MIN_T = 0.08  # ... and at least this far from white (the band is at 0.2)
LINE_T = 0.5  # a line pixel (the band's colour is at 0.2, the line's at 1)
#: The DQN line where a reader can read it by hand: (game, frames): (value, tolerance).
KNOWN_READINGS: dict[tuple[str, int], tuple[float, float]] = {
    ("freeway", 500_000): (34.6, 0.5),
    ("breakout", 500_000): (8.25, 0.3),
    ("asterix", 500_000): (1.01, 0.3),
    ("asterix", 1_000_000): (7.3, 0.5),
}


# -- reading the checkout --------------------------------------------------------------------


def read_figure(minatar: Path, name: str) -> bytes:
    """The bytes of ``FIGURES[name]``: from the work tree, or ``git show HEAD:`` of a bare
    repository."""
    path = minatar / FIGURES[name]
    if path.is_file():
        return path.read_bytes()
    done = subprocess.run(
        ["git", "--git-dir", str(minatar), "show", f"HEAD:{FIGURES[name]}"], capture_output=True
    )
    if done.returncode != 0:
        raise FileNotFoundError(f"{path}: not found, and {minatar} is not a git directory")
    return done.stdout


def read_at(minatar: Path, commit: str, path: str) -> bytes:
    """``git show commit:path`` of a checkout or a bare repository."""
    for where in (["-C", str(minatar)], ["--git-dir", str(minatar)]):
        done = subprocess.run(["git", *where, "show", f"{commit}:{path}"], capture_output=True)
        if done.returncode == 0:
            return done.stdout
    raise FileNotFoundError(
        f"{minatar}: no {path} at {commit} (a clone with its history is needed: git clone "
        "https://github.com/kenjyoung/MinAtar, not --depth 1)"
    )


def source_commit(minatar: Path) -> str:
    for where in (["-C", str(minatar)], ["--git-dir", str(minatar)]):
        done = subprocess.run(["git", *where, "rev-parse", "HEAD"], capture_output=True, text=True)
        if done.returncode == 0:
            return done.stdout.strip()
    return "unknown (not a git checkout)"


def rgb(data: bytes) -> np.ndarray:
    """float ``[H, W, 3]`` of a single-frame GIF (both figures are)."""
    from PIL import Image

    with Image.open(io.BytesIO(data)) as image:
        if getattr(image, "n_frames", 1) != 1:
            raise ValueError(f"expected a single-frame GIF, got {image.n_frames} frames")
        return np.asarray(image.convert("RGB"), np.float64)


# -- axes ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Box:
    """A panel's frame in pixel indices: the outer edge of each spine and the first pixel
    inside it."""

    left: int
    left_inner: int
    right: int
    right_inner: int
    top: int
    top_inner: int
    bottom: int
    bottom_inner: int


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(start, end)`` of each run of True, end exclusive."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _line_groups(dark: np.ndarray, min_length: int) -> list[tuple[int, int, int, int]]:
    """Spines along the rows of ``dark``: ``(first row, last row, start, end)`` of each group
    of adjacent rows whose dark runs of ``min_length`` or more end at the same column."""
    groups: list[list[tuple[int, int, int]]] = []
    for r in range(dark.shape[0]):
        for s, e in _runs(dark[r]):
            if e - s < min_length:
                continue
            for group in groups:
                if r - group[-1][0] <= 1 and abs(e - group[-1][2]) <= 3:
                    group.append((r, s, e))
                    break
            else:
                groups.append([(r, s, e)])
    return [
        (
            g[0][0],
            g[-1][0],
            int(np.median([s for _, s, _ in g])),
            int(np.median([e for *_, e in g])),
        )
        for g in groups
    ]


def find_boxes(image: np.ndarray) -> list[Box]:
    """Every panel's frame, in reading order."""
    dark = image.max(axis=2) < DARK
    rows, cols = _line_groups(dark, 300), _line_groups(dark.T, 200)
    boxes = []
    for top in rows:
        below = [b for b in rows if b[0] > top[1] + 50 and abs(b[3] - top[3]) <= 15]
        if not below:
            continue
        bottom = min(below, key=lambda b: b[0])
        sides = [
            c for c in cols
            if c[2] <= top[0] + 3 and c[3] >= bottom[1] - 3 and top[2] - 20 <= c[0] <= top[3] + 5
        ]  # fmt: skip
        if len(sides) < 2:
            continue
        left, right = min(sides, key=lambda c: c[0]), max(sides, key=lambda c: c[0])
        boxes.append(
            Box(
                left=left[0], left_inner=left[1] + 1, right=right[1], right_inner=right[0] - 1,
                top=top[0], top_inner=top[1] + 1, bottom=bottom[1], bottom_inner=bottom[0] - 1,
            )
        )  # fmt: skip
    boxes.sort(key=lambda b: (round(b.top / 100), b.left))
    return boxes


def _centres(profile: np.ndarray, offset: int, threshold: float) -> np.ndarray:
    """The intensity-weighted centres of the runs of ``profile`` above ``threshold``."""
    return np.array(
        [
            offset + s + float(np.average(np.arange(e - s), weights=profile[s:e]))
            for s, e in _runs(profile > threshold)
        ]
    )


def find_ticks(image: np.ndarray, box: Box) -> tuple[np.ndarray, np.ndarray]:
    """The tick marks' centres in the order of their labels, ``(x columns left to right,
    y rows bottom to top)``: dark runs in a strip of rows just below the bottom spine and of
    columns just left of the left spine."""
    darkness = 255.0 - image.mean(axis=2)
    below = darkness[box.bottom + 2 : box.bottom + 7, box.left - 8 : box.right + 9].mean(axis=0)
    beside = darkness[box.top - 8 : box.bottom + 9, box.left - 7 : box.left - 2].mean(axis=1)
    return _centres(below, box.left - 8, 100.0), _centres(beside, box.top - 8, 100.0)[::-1]


@dataclass(frozen=True)
class Scale:
    """pixel = intercept + slope * label, fitted to an axis' ticks."""

    ticks: tuple[float, ...]  # the tick centres, pixels
    intercept: float
    slope: float
    residual_px: float  # the largest |tick - fit|
    other: str | None = None  # the other scale tried
    other_residual_px: float | None = None  # the largest residual of a fit on that scale

    @property
    def residual_units(self) -> float:
        return self.residual_px / abs(self.slope)

    def value(self, pixel):
        return (np.asarray(pixel, np.float64) - self.intercept) / self.slope

    def pixel(self, value):
        return self.intercept + self.slope * np.asarray(value, np.float64)


def _max_residual(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    slope, intercept = np.polyfit(x, y, 1)
    return float(intercept), float(slope), float(np.max(np.abs(y - (intercept + slope * x))))


def fit_scale(
    pixels: np.ndarray,
    labels: tuple[float, ...],
    what: str,
    other: tuple[str, Callable[[np.ndarray], np.ndarray]] | None = None,
) -> Scale:
    """The linear fit of ``pixels`` against ``labels``; ``other``, ``(name, transform)``,
    fits the ticks against ``transform(labels)`` too (over the labels it is finite at)."""
    x = np.asarray(labels, np.float64)
    if len(pixels) != len(x):
        raise ValueError(
            f"{what}: found {len(pixels)} ticks at {np.round(pixels, 1).tolist()}, "
            f"expected {len(x)} for the labels {labels}"
        )
    intercept, slope, residual = _max_residual(x, pixels)
    other_residual = None
    if other is not None:
        with np.errstate(divide="ignore"):
            transformed = other[1](x)
        ok = np.isfinite(transformed)
        other_residual = _max_residual(transformed[ok], pixels[ok])[2]
    return Scale(
        tuple(float(p) for p in pixels), intercept, slope, residual,
        None if other is None else other[0], other_residual,
    )  # fmt: skip


# -- colours ---------------------------------------------------------------------------------


def _hue(colour: np.ndarray) -> float:
    return colorsys.rgb_to_hsv(*(np.asarray(colour, np.float64) / 255.0))[0] * 360.0


def legend_patches(image: np.ndarray, boxes: list[Box]) -> list[np.ndarray]:
    """The median colour of each legend patch, top to bottom: the saturated blocks right of
    the top row's rightmost panel."""
    top_row = [b for b in boxes if b.top < min(x.top for x in boxes) + 50]
    region = image[: max(b.bottom for b in top_row), max(b.right for b in top_row) + 10 :]
    saturated = (region.max(axis=2) - region.min(axis=2)) > 60
    patches = [
        np.median(region[s:e][saturated[s:e]], axis=0)
        for s, e in _runs(saturated.any(axis=1))
        if e - s >= 20
    ]
    if not patches:
        raise ValueError("no legend right of the top row's panels")
    return patches


def line_colour(image: np.ndarray, boxes: list[Box], patch: np.ndarray) -> np.ndarray:
    """The frequent saturated colour inside the panels nearest in hue to ``patch``."""
    inside = np.concatenate(
        [
            image[b.top_inner : b.bottom_inner + 1, b.left_inner : b.right_inner + 1].reshape(-1, 3)
            for b in boxes
        ]
    )
    inside = inside[(inside.max(axis=1) - inside.min(axis=1)) > 100]
    colours, counts = np.unique(inside, axis=0, return_counts=True)
    candidates = colours[counts >= 0.05 * counts.max()]
    gap = [abs(_hue(c) - _hue(patch)) for c in candidates]
    return candidates[int(np.argmin([min(g, 360 - g) for g in gap]))]


def along(pixels: np.ndarray, colour: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(t, cos)`` of each pixel ``[..., 3]``: how far it lies from white towards ``colour``
    (1 at the colour), and the cosine of its angle off that direction."""
    direction = WHITE - colour
    offset = WHITE - pixels
    t = offset @ direction / (direction @ direction)
    norm = np.linalg.norm(offset, axis=-1) * np.linalg.norm(direction)
    cos = np.divide(offset @ direction, norm, out=np.zeros_like(t), where=norm > 0)
    return t, cos


def _other_curve(pixel: np.ndarray, colour: np.ndarray) -> bool:
    """Whether ``pixel`` is another curve's: saturated, and off the white-to-colour line."""
    t, cos = along(pixel[None, :], colour)
    return bool(pixel.max() - pixel.min() > 40 and not (cos[0] >= MIN_COS and t[0] >= MIN_T))


# -- tracing a curve -------------------------------------------------------------------------


@dataclass(frozen=True)
class Trace:
    """Per column inside a box (nan where the line is not read): the line's centre row, the
    drawn extent's top and bottom edges (fractional rows), and whether shade shows past the
    line."""

    columns: np.ndarray
    centre: np.ndarray
    top: np.ndarray
    bottom: np.ndarray
    shade: np.ndarray


def trace(image: np.ndarray, box: Box, colour: np.ndarray) -> Trace:
    columns = np.arange(box.left_inner, box.right_inner + 1)
    centre, top, bottom, thickness = (np.full(columns.size, np.nan) for _ in range(4))
    shade, beside_other = np.zeros(columns.size, bool), np.zeros(columns.size, bool)
    first = box.top_inner
    for i, c in enumerate(columns):
        t, cos = along(image[box.top_inner : box.bottom_inner + 1, c], colour)
        ours = (cos >= MIN_COS) & (t >= MIN_T)
        line = ours & (t >= LINE_T)
        if not line.any():
            continue
        s, e = max(_runs(ours), key=lambda run: int(line[run[0] : run[1]].sum()))
        if s == 0 or e == t.size:  # cut by a spine
            continue
        run_t = np.clip(t[s:e], 0, 1)
        weights = np.clip((run_t - 0.25) / 0.75, 0, 1)
        centre[i] = first + float(np.average(np.arange(s, e), weights=weights))
        inner_top, inner_bottom = run_t[min(1, e - s - 1)], run_t[max(-2, s - e)]
        top[i] = first + s + 0.5 - min(1.0, run_t[0] / max(inner_top, 1e-9))
        bottom[i] = first + e - 1.5 + min(1.0, run_t[-1] / max(inner_bottom, 1e-9))
        on_line = np.flatnonzero(run_t >= LINE_T)
        band_coloured = (run_t >= 0.12) & (run_t <= 0.28)  # alpha 0.2 over white, quantised
        shade[i] = (
            band_coloured[: on_line[0]].sum() >= 2 or band_coloured[on_line[-1] + 1 :].sum() >= 2
        )
        thickness[i] = on_line.size
        beside_other[i] = _other_curve(image[first + s - 1, c], colour) or _other_curve(
            image[first + e, c], colour
        )
    # Beside another curve the run is a full reading only if that curve did not cover part
    # of it: its line is as thick as in the clean columns around it.
    clean = np.where(beside_other, np.nan, thickness)
    for i in np.flatnonzero(beside_other):
        around = clean[max(0, i - 15) : i + 16]
        reference = np.nanmedian(around if np.isfinite(around).any() else clean)
        if not thickness[i] >= 0.9 * reference:
            centre[i] = top[i] = bottom[i] = np.nan
    return Trace(columns, centre, top, bottom, shade)


def _interpolate(trace_: Trace, x: np.ndarray, field: np.ndarray, reach: float = 4.0) -> np.ndarray:
    """``field`` at columns ``x``: linear between the columns where it is read, the nearest
    reading up to ``reach`` columns past them (a curve's ends meet the spines), else nan."""
    seen = np.isfinite(field)
    columns, values = trace_.columns[seen], field[seen]
    inside = (x >= columns[0] - reach) & (x <= columns[-1] + reach)
    return np.where(inside, np.interp(x, columns, values), np.nan)


# -- the two figures -------------------------------------------------------------------------


@dataclass(frozen=True)
class Panel:
    game: str
    x: Scale
    y: Scale
    trace: Trace


def read_panels(
    image: np.ndarray, ticks: dict, x_other: tuple[str, Callable]
) -> tuple[list[Panel], np.ndarray]:
    """Every panel's scales and DQN trace, and the DQN colour."""
    boxes = find_boxes(image)
    if len(boxes) != len(GAMES):
        raise ValueError(f"found {len(boxes)} panels, expected {len(GAMES)}")
    colour = line_colour(image, boxes, legend_patches(image, boxes)[0])
    panels = []
    for game, box in zip(GAMES, boxes, strict=True):
        x_ticks, y_ticks = find_ticks(image, box)
        x_labels, y_labels = ticks[game]
        x = fit_scale(x_ticks, x_labels, f"{game} x", x_other)
        y = fit_scale(y_ticks, y_labels, f"{game} y")
        panels.append(Panel(game, x, y, trace(image, box, colour)))
    return panels, colour


def learning_rows(panels: list[Panel]) -> list[dict]:
    """``FRAME_GRID``'s rows of each game where its DQN line is read."""
    rows = []
    for p in panels:
        x = p.x.pixel(FRAME_GRID / LEARNING_X_UNIT)
        fields = [
            _interpolate(p.trace, x, f) for f in (p.trace.centre, p.trace.bottom, p.trace.top)
        ]
        shade = _interpolate(p.trace, x, p.trace.shade.astype(float))
        for f, centre, bottom, top, s in zip(FRAME_GRID, *fields, shade, strict=True):
            if np.isfinite(centre):
                rows.append(
                    {
                        "game": p.game,
                        "frames": int(f),
                        "mean": round(float(p.y.value(centre)), 3),
                        "band_low": round(float(p.y.value(bottom)), 3),
                        "band_high": round(float(p.y.value(top)), 3),
                        "shade_visible": int(s >= 0.5),
                    }
                )
    return rows


def _segment_ends(p: Panel, field: np.ndarray, a: float, b: float) -> tuple[float, float] | None:
    """The straight line through ``field`` over the middle 60% of the columns between the x
    values ``a`` and ``b``, at ``a`` and at ``b``; None where fewer than 10 columns are read."""
    xa, xb = float(p.x.pixel(a)), float(p.x.pixel(b))
    span = xb - xa
    keep = (p.trace.columns >= xa + 0.2 * span) & (p.trace.columns <= xb - 0.2 * span)
    keep &= np.isfinite(field)
    if keep.sum() < 10:
        return None
    slope, intercept = np.polyfit(p.trace.columns[keep], field[keep], 1)
    return intercept + slope * xa, intercept + slope * xb


def sensitivity_rows(panels: list[Panel]) -> list[dict]:
    """One row per integer log2 step size that a panel's DQN line reaches."""
    rows = []
    for p in panels:
        seen = p.trace.columns[np.isfinite(p.trace.centre)]
        first = math.ceil(float(p.x.value(seen.min())) - 0.5)
        last = math.floor(float(p.x.value(seen.max())) + 0.5)
        for k in range(first, last + 1):
            at_k: dict[str, list[float]] = {"centre": [], "top": [], "bottom": [], "shade": []}
            for a, b, end in ((k - 1, k, 1), (k, k + 1, 0)):  # the segments left and right
                for name in at_k:
                    field = getattr(p.trace, name).astype(np.float64)
                    ends = _segment_ends(p, field, a, b)
                    if ends is not None:
                        at_k[name].append(ends[end])
            if not at_k["centre"]:
                continue
            centres = [float(p.y.value(v)) for v in at_k["centre"]]
            rows.append(
                {
                    "game": p.game,
                    "log2_step_size": k,
                    "final_mean": round(float(np.mean(centres)), 3),
                    "band_low": round(float(p.y.value(np.mean(at_k["bottom"]))), 3),
                    "band_high": round(float(p.y.value(np.mean(at_k["top"]))), 3),
                    "shade_visible": int(np.mean(at_k["shade"]) >= 0.5),
                    "segments_disagree_by": round(float(np.ptp(centres)), 3),
                }
            )
    return rows


# -- the check -------------------------------------------------------------------------------


def learning_at(rows: list[dict], game: str, frames: int) -> dict | None:
    found = [r for r in rows if r["game"] == game and int(r["frames"]) == frames]
    return found[0] if found else None


def _half(row: dict) -> float:
    return (float(row["band_high"]) - float(row["band_low"])) / 2


def _within(end: dict, points: list[dict]) -> list[int]:
    """The log2 step sizes whose sensitivity point lies within the two drawn half-widths of
    the curve's reading ``end``."""
    return [
        int(r["log2_step_size"])
        for r in points
        if abs(float(end["mean"]) - float(r["final_mean"])) <= _half(end) + _half(r)
    ]


def end_points(learning: list[dict], sensitivity: list[dict]) -> list[dict]:
    """Per game: the curve at 5M frames, the sensitivity figure's best step size, and every
    step size whose point lies within the two drawn half-widths of the curve's end."""
    found = []
    for game in GAMES:
        end = learning_at(learning, game, 5_000_000)
        points = [r for r in sensitivity if r["game"] == game]
        if end is None or not points:
            continue
        best = max(points, key=lambda r: float(r["final_mean"]))
        within = _within(end, points)
        found.append({"game": game, "end": end, "best": best, "within": within})
    return found


def first_version_ends(first: list[dict], sensitivity: list[dict]) -> list[dict]:
    """Per game: the first version's last reading at or after ``FIRST_VERSION_END``, and every
    step size of the sensitivity figure whose point lies within the two drawn half-widths."""
    found = []
    for game in GAMES:
        rows = [r for r in first if r["game"] == game and int(r["frames"]) >= FIRST_VERSION_END]
        points = [r for r in sensitivity if r["game"] == game]
        if not rows or not points:
            continue
        end = max(rows, key=lambda r: int(r["frames"]))
        within = _within(end, points)
        nearest = min(points, key=lambda r: abs(float(end["mean"]) - float(r["final_mean"])))
        found.append({"game": game, "end": end, "within": within, "nearest": nearest})
    return found


def check(
    learning: list[dict], sensitivity: list[dict], first: list[dict] | None = None
) -> list[str]:
    """The failures (none when the reading passes): each learning curve's 5M end point must
    equal the sensitivity figure's point at the game's best step size within the two drawn
    half-widths, the DQN line must match ``KNOWN_READINGS``, and the first version's ends
    must lie nearest the preset's step size where the sweep separates it (Seaquest, Asterix)."""
    failures = []
    ends = {e["game"]: e for e in first_version_ends(first or [], sensitivity)}
    for game in ("seaquest", "asterix") if first is not None else ():
        nearest = ends[game]["nearest"]["log2_step_size"] if game in ends else None
        if nearest is None or int(nearest) != PRESET_LOG2_STEP:
            failures.append(
                f"{game}: the first version's end lies nearest 2^{nearest}, not the preset's "
                f"2^{PRESET_LOG2_STEP}"
            )
    ends = end_points(learning, sensitivity)
    for game in sorted(set(GAMES) - {e["game"] for e in ends}):
        failures.append(f"{game}: no reading at 5M frames or in the sensitivity figure")
    for e in ends:
        if int(e["best"]["log2_step_size"]) not in e["within"]:
            failures.append(
                f"{e['game']}: the curve at 5M ({float(e['end']['mean']):.2f}) is not within "
                f"the drawn widths of the best step size 2^{e['best']['log2_step_size']} "
                f"({float(e['best']['final_mean']):.2f})"
            )
    for (game, frames), (value, tolerance) in KNOWN_READINGS.items():
        row = learning_at(learning, game, frames)
        if row is None or abs(float(row["mean"]) - value) > tolerance:
            read = "nothing" if row is None else f"{float(row['mean']):.2f}"
            failures.append(
                f"{game} at {frames:,} frames: read {read}, expected {value} ± {tolerance}"
            )
    return failures


# -- output ----------------------------------------------------------------------------------


def write_csv(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


METHOD = """\
Each figure is one frame of a GIF (256-colour palette). The script finds each panel's box
(the long dark runs of its spines), then its tick marks (short dark runs just outside the
bottom and left spines, intensity-weighted centres), and fits pixel = a + b · label by least
squares to the labels printed beside them (typed into the script; a panel whose tick count
differs is refused). The DQN line's colour is the frequent saturated colour inside the
panels nearest in hue to the legend's first patch ("DQN"). A pixel is part of the DQN drawing
when its colour lies on the line from white to that colour (within 5.7°); its position t
along it is 1 on the line and 0.2 in the shaded band, which the figures draw at alpha 0.2
over white. In each pixel column the run of such pixels holding the most line pixels
(t ≥ 0.5) gives the line's centre (weighted by t) and the drawn extent, line and shade
together (`band_low`, `band_high`; antialiased end pixels count as fractions). Where the
shade does not show past the line (`shade_visible` 0, most of the curves: 30 runs give a
narrow band) the band is narrower than the line, and the extent is the line's own: an upper
bound on the band, not the band. Where another curve is drawn over the DQN line (a run
beside another colour, thinner than the DQN line around it) the column is left out and its
neighbours are interpolated; where the DQN line is hidden for a stretch, no row is written.
The learning curves are sampled every 10,000 frames (one pixel column is about 7,200
frames). The sensitivity figure's values are at integer log2 step sizes, where straight
segments meet: each segment's centre and edges are fitted by a straight line over the middle
60% of its columns and evaluated at its ends, and a vertex is the mean of the two segments
meeting there (`segments_disagree_by`)."""


def readme(
    commit: str,
    digests: dict[str, str],
    colour: np.ndarray,
    panels: dict[str, list[Panel]],
    learning: list[dict],
    sensitivity: list[dict],
    failures: list[str],
    first: list[dict],
) -> str:
    lines = [
        "# The MinAtar paper's DQN curves, digitised",
        "",
        "The DQN curves of the two figures in kenjyoung/MinAtar's README, read pixel by pixel "
        "by `benchmarks/minatar_reference.py`, with their drawn bands. The figures stay in their "
        "repository (GPL-3.0); this folder holds the readings.",
        "",
        "```bash",
        "git clone https://github.com/kenjyoung/MinAtar",
        f"git -C MinAtar checkout {commit[:7]}",
        "python benchmarks/minatar_reference.py --minatar MinAtar",
        "```",
        "",
        f"Source: kenjyoung/MinAtar at `{commit}`, "
        + ", ".join(
            f"`{FIGURES[n]}` (sha256 `{d[:12]}…`)" for n, d in digests.items() if n in FIGURES
        )
        + f"; and `{FIRST_VERSION[1]}` at `{FIRST_VERSION[0]}` (sha256 "
        f"`{digests['first_version'][:12]}…`), the figure of the paper's first version. The DQN "
        f"line's colour: RGB {tuple(int(c) for c in colour)}.",
        "",
        "- `learning_curves.csv`: `game, frames, mean, band_low, band_high, shade_visible`, every "
        "10,000 frames where the line can be read: the figure's 100-episode moving average of the "
        "training returns, mean of 30 runs.",
        "- `sensitivity.csv`: `game, log2_step_size, final_mean, band_low, band_high, "
        "shade_visible, segments_disagree_by`: the mean return of the final 100 episodes at each "
        "step size 2^k that the DQN line reaches.",
        "- `learning_curves_first_version.csv`: the same columns as `learning_curves.csv`, read "
        "from the first version's figure (below).",
        "",
        "## What the band is",
        "",
        'MinAtar\'s README: "Each curve is the average of 30 independent runs". Its plotting '
        "script, `examples/plot_return.py`, draws with `sns.tsplot(data=y, time=...)` and no `ci` "
        "argument: tsplot's default band is a 68% bootstrap interval of the mean (`ci=68`, "
        "`n_boot=5000`), about ±1 standard error over the 30 runs, drawn at alpha 0.2. The "
        "figures' bands are drawn the same way. Under the normal approximation a 68% interval "
        "is ±1 SE, so a 95% interval is ±1.96 times the band's half-width.",
        "",
        "The same script back-fills the early curve: `process_data` fills every frame before a "
        "run's first full 100-episode window with that window's mean. Freeway's episodes last "
        "2,501 frames, so its curve is flat at the mean of the first 100 episodes up to about "
        "250,000 frames; the other games' windows fill within the first tens of thousands of "
        "frames.",
        "",
        "## Method",
        "",
        METHOD,
        "",
        "## Axis fits",
        "",
        "Largest residual of the tick fit, in pixels and in the axis' units, and of the same "
        "ticks fitted on the other scale (x only): the frames axis against log(frames) over "
        "its positive ticks, the step-size axis against the step size 2^label itself. The "
        "small linear residuals and the large other ones say that the frames axis is linear "
        "and the step-size axis is logarithmic in the step size (linear in log2).",
        "",
        "| figure | game | x ticks (px) | x residual | x on the other scale | y ticks (px) | "
        "y residual | one pixel in y |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for figure, figure_panels in panels.items():
        for p in figure_panels:
            unit = "log2 α" if figure == "sensitivity" else "M frames"
            lines.append(
                f"| {figure} | {p.game} | {', '.join(f'{t:.1f}' for t in p.x.ticks)} | "
                f"{p.x.residual_px:.2f} px ({p.x.residual_units:.4f} {unit}) | "
                f"{p.x.other_residual_px:.1f} px | {', '.join(f'{t:.1f}' for t in p.y.ticks)} | "
                f"{p.y.residual_px:.2f} px ({p.y.residual_units:.3f}) | {1 / abs(p.y.slope):.3f} |"
            )
    lines += [
        "",
        "## Readings",
        "",
        "The DQN line (and its drawn extent) at the frame counts the summaries use; – where "
        "it cannot be read:",
        "",
        *readings_table(learning),
    ]
    hidden = []
    for game in GAMES:
        frames = [int(r["frames"]) for r in learning if r["game"] == game]
        if frames and frames[0] > FRAME_GRID[0]:
            hidden.append(f"{game} before {frames[0]:,} frames")
    if hidden:
        lines += [
            "",
            "No reading (the DQN line lies under other curves, or rises along the left spine): "
            + "; ".join(hidden)
            + ".",
        ]
    lines += [
        "",
        "## Checks",
        "",
        "At 5M frames a learning curve is the mean of its runs' final 100 episodes, the "
        "quantity of the sensitivity figure. Each curve's end against the sensitivity points "
        "(the step sizes listed are those whose point lies within the two readings' drawn "
        f"half-widths of the curve's end; `presets.MINATAR`'s step size is 2^{PRESET_LOG2_STEP}):",
        "",
        "| game | curve at 5M | best step size in the sweep | its final mean | "
        f"2^{PRESET_LOG2_STEP} | step sizes within the widths |",
        "|---|---|---|---|---|---|",
    ]
    ends = end_points(learning, sensitivity)
    for e in ends:
        preset = [r for r in sensitivity if r["game"] == e["game"]
                  and int(r["log2_step_size"]) == PRESET_LOG2_STEP]  # fmt: skip
        lines.append(
            f"| {e['game']} | {float(e['end']['mean']):.2f} ± {_half(e['end']):.2f} | "
            f"2^{e['best']['log2_step_size']} | {float(e['best']['final_mean']):.2f} ± "
            f"{_half(e['best']):.2f} | "
            + (f"{float(preset[0]['final_mean']):.2f}" if preset else "–")
            + f" | {', '.join(f'2^{k}' for k in e['within'])} |"
        )
    excluded = [e["game"] for e in ends if PRESET_LOG2_STEP not in e["within"]]
    flat = [e["game"] for e in ends if PRESET_LOG2_STEP in e["within"]]
    lines += [
        "",
        "Every curve's end lies within the widths of its game's best step size. It excludes "
        f"2^{PRESET_LOG2_STEP} for {', '.join(excluded) or 'no game'}; for "
        f"{', '.join(flat) or 'no game'} the sweep is flat within the widths around "
        f"2^{PRESET_LOG2_STEP}, and the end cannot tell the step sizes apart. The learning "
        "curves most likely show each game's best step size from the sweep.",
        "",
        "Readings a reader can take off the figure by hand: "
        + "; ".join(
            f"{game} at {frames:,} frames {value}"
            for (game, frames), (value, _) in KNOWN_READINGS.items()
        )
        + ". "
        + ("All checks pass." if not failures else "Failed: " + "; ".join(failures)),
        "",
    ]
    return "\n".join(lines + first_version_section(first, learning, sensitivity))


def first_version_section(
    first: list[dict], learning: list[dict], sensitivity: list[dict]
) -> list[str]:
    """The README's account of the first version's figure: its ends against the sensitivity
    figure, and its readings."""
    lines = [
        "## The first version's figure, at the preset's step size",
        "",
        f"`{FIRST_VERSION[1]}`, added at `{FIRST_VERSION[0]}` and shown in MinAtar's README "
        "until 87c2bc8 replaced it with the two figures above, is the figure of the paper's "
        "first version: DQN's learning curves (30 runs each, read here as above) beside DQN "
        "without replay, DQN without a target network and actor-critic. `examples/dqn.py` has "
        "one step size, 2.5e-4 (2^-11.97, `presets.MINATAR`'s), unchanged from the first commit "
        "to today but for an unused momentum constant; the first version swept no step size. "
        "Its curves' ends test that they are at it: each game's last reading at or after "
        f'{FIRST_VERSION_END:,} frames ("DQN without target" covers the DQN line at 5M in '
        "three panels) against the sensitivity figure's points:",
        "",
        f"| game | first version's end | 2^{PRESET_LOG2_STEP}'s final mean | nearest point | "
        "step sizes within the widths | the later learning curve at 5M |",
        "|---|---|---|---|---|---|",
    ]
    for e in first_version_ends(first, sensitivity):
        preset = [r for r in sensitivity if r["game"] == e["game"]
                  and int(r["log2_step_size"]) == PRESET_LOG2_STEP]  # fmt: skip
        later = learning_at(learning, e["game"], 5_000_000)
        lines.append(
            f"| {e['game']} | {float(e['end']['mean']):.2f} ± {_half(e['end']):.2f} at "
            f"{int(e['end']['frames']) / 1e6:g}M | "
            + (f"{float(preset[0]['final_mean']):.2f} ± {_half(preset[0]):.2f}" if preset else "–")
            + f" | 2^{e['nearest']['log2_step_size']} | "
            + (", ".join(f"2^{k}" for k in e["within"]) or "none")
            + " | "
            + (f"{float(later['mean']):.2f}" if later else "–")
            + " |"
        )
    lines += [
        "",
        "Where the sweep separates the preset's step size from the later curves' (Seaquest and "
        "Asterix, whose later curves end near 2^-13's point), the first version's ends lie "
        "nearest 2^-12 and far from the later curves: its curves are at the preset's step "
        "size, as its script has it. Freeway's and Space Invaders' sweeps are flat within the "
        "widths around 2^-12, so there the ends cannot tell step sizes apart; Breakout's end "
        "lies nearest 2^-11 (its moving average is noisy, ±0.3 from column to column, late in "
        "the run) and does not confirm it. So the first version's curves, not the later ones, "
        "are the reference for `presets.MINATAR` as it is; the later ones are the reference "
        "for each game's best step size.",
        "",
        "Readings of the first version's DQN line (its drawn extent); – where another curve "
        "covers it:",
        "",
        *readings_table(first),
        "",
    ]
    return lines


def readings_table(rows: list[dict]) -> list[str]:
    """The DQN line and its drawn extent at ``REPORTED_FRAMES``, a row per game (– where it
    has no reading)."""
    lines = [
        "| game | " + " | ".join(f"{f:,}" for f in REPORTED_FRAMES) + " |",
        "|---|" + "---|" * len(REPORTED_FRAMES),
    ]
    for game in GAMES:
        cells = []
        for f in REPORTED_FRAMES:
            row = learning_at(rows, game, f)
            cells.append(
                "–" if row is None
                else f"{float(row['mean']):.2f} ({float(row['band_low']):.2f}–{float(row['band_high']):.2f})"
            )  # fmt: skip
        lines.append(f"| {game} | " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minatar", type=Path, required=True, help="a kenjyoung/MinAtar checkout")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"default: {DEFAULT_OUT}")
    args = parser.parse_args(argv)
    data = {name: read_figure(args.minatar, name) for name in FIGURES}
    data["first_version"] = read_at(args.minatar, *FIRST_VERSION)
    learning_panels, colour = read_panels(
        rgb(data["learning"]), LEARNING_TICKS, ("log(frames)", np.log)
    )
    first_panels, _ = read_panels(
        rgb(data["first_version"]), FIRST_VERSION_TICKS, ("log(frames)", np.log)
    )
    first = learning_rows(first_panels)
    sensitivity_panels, _ = read_panels(
        rgb(data["sensitivity"]), SENSITIVITY_TICKS, ("step size", lambda k: np.exp2(k))
    )
    learning, sensitivity = learning_rows(learning_panels), sensitivity_rows(sensitivity_panels)
    failures = check(learning, sensitivity, first)
    commit = source_commit(args.minatar)
    digests = {name: hashlib.sha256(d).hexdigest() for name, d in data.items()}
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / "learning_curves.csv", learning)
    write_csv(args.out / "sensitivity.csv", sensitivity)
    write_csv(args.out / "learning_curves_first_version.csv", first)
    panels = {
        "learning": learning_panels,
        "sensitivity": sensitivity_panels,
        "first version": first_panels,
    }
    text = readme(commit, digests, colour, panels, learning, sensitivity, failures, first)
    (args.out / "README.md").write_text(text)
    for line in failures:
        print("check failed:", line, file=sys.stderr)
    print(f"kenjyoung/MinAtar {commit}: wrote {args.out}/learning_curves.csv, sensitivity.csv, "
          f"learning_curves_first_version.csv, README.md; {'every check passes' if not failures else f'{len(failures)} checks failed'}")  # fmt: skip
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
