"""Figures (PNG, matplotlib Agg) and the self-contained HTML page of a ``validate hil`` report.

Each figure follows one of the paper's Figs. 8-11 and answers its question at a glance
(docs/validation.md, "The report"):

- row 1, the signals: the reference (the virtual model, or the truth) as a thick pale line and
  the subject (snakesense) as a thin line of the same colour on top, so both show where they
  coincide; at most ``MAX_TIME_CURVES`` joints or platforms, spread along the chain; Euler
  angles are broken where they wrap at +-180 deg instead of drawn across the plot;
- row 2, the absolute error over time: the largest |error| of each of ``ERROR_BINS`` time
  bins, on a log scale (1e-14 rounding and 1 mm errors both read); angle differences wrapped
  to (-180, 180];
- row 3, every joint or body: MAE and max |error| as bars on a log scale (the numbers of
  report.json), with the tolerance of ``--check`` on the HIL comparison;
- orientations add the rotation angle between the two orientations (convention-free) beside
  roll, pitch, yaw, and positions the length of the position error |dP| beside x, y, z.

Signals are drawn through a min/max envelope of at most ``MAX_PLOT_POINTS`` points per line,
so peaks stay visible. report.html embeds the PNGs as base64 data URIs and has no external
resources.
"""

from __future__ import annotations

import base64
import html as _html
from pathlib import Path
from typing import Any

import numpy as np

from ..model.rotations import rotation_angle_deg, wrap_deg

MAX_PLOT_POINTS = 4000
MAX_TIME_CURVES = 5     # joints or platforms drawn over time (all are in the bars)
ERROR_BINS = 150        # time bins of the error-over-time plots (the largest |error| of each)
TITLES = {"hil": ("Algorithm vs virtual model (HIL)", "snakesense", "virtual model"),
          "accuracy": ("Estimate vs truth (accuracy)", "estimate", "truth")}
FIGURE_KINDS = ("joints", "positions", "orientations", "g")
GIMBAL_NOTE_PITCH_DEG = 80.0  # |pitch| from which the page calls an Euler error a gimbal-lock one

_REF_STYLE = {"lw": 4.5, "alpha": 0.3, "solid_capstyle": "butt", "zorder": 2}   # the reference: thick, pale
_SUBJECT_STYLE = {"lw": 1.0, "alpha": 1.0, "zorder": 3}                         # the subject: thin, on top
_MAE_COLOUR, _MAX_COLOUR = "#9ecae1", "#08519c"


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def envelope(t_s: np.ndarray, y: np.ndarray, points: int = MAX_PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most ~``points`` points of (t, y) keeping each bin's minimum and maximum, in time order."""
    if len(t_s) <= points:
        return t_s, y
    bins = points // 2
    edges = np.linspace(0, len(t_s), bins + 1).astype(int)
    tt, yy = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        seg = y[lo:hi]
        a, b = int(np.argmin(seg)), int(np.argmax(seg))
        for k in sorted({a, b}):
            tt.append(t_s[lo + k])
            yy.append(seg[k])
    return np.asarray(tt), np.asarray(yy)


def break_wraps(t_s: np.ndarray, angle_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, angle) with a NaN between consecutive points that differ by more than 180 deg: an angle
    that wraps from +180 to -180 is drawn as leaving at the top and coming back at the bottom."""
    jumps = np.flatnonzero(np.abs(np.diff(angle_deg)) > 180.0) + 1
    return np.insert(t_s.astype(float), jumps, np.nan), np.insert(angle_deg.astype(float), jumps, np.nan)


def binned_max(t_s: np.ndarray, values: np.ndarray, bins: int = ERROR_BINS) -> tuple[np.ndarray, np.ndarray]:
    """(time of each bin's largest value, that value) over ``bins`` equal runs of frames."""
    values = np.asarray(values, dtype=float)
    if len(values) <= bins:
        return np.asarray(t_s, dtype=float), values
    edges = np.linspace(0, len(values), bins + 1).astype(int)
    k = np.array([lo + int(np.argmax(values[lo:hi])) for lo, hi in zip(edges[:-1], edges[1:])])
    return np.asarray(t_s, dtype=float)[k], values[k]


def chosen(count: int, most: int = MAX_TIME_CURVES) -> list[int]:
    """Indices of at most ``most`` of ``count`` items, the first and the last among them, evenly spread."""
    return sorted({int(round(v)) for v in np.linspace(0, count - 1, min(count, most))})


def _log_positive(ax: Any, t: np.ndarray, y: np.ndarray, **style: Any) -> None:
    """Plot on a log axis; exact zeros (no error at all) leave gaps rather than vanish silently."""
    ax.plot(t, np.where(y > 0, y, np.nan), **style)


def _decades(ax: Any, values: list[np.ndarray], at_least: float = 100.0) -> None:
    """Log y limits around the positive ``values`` spanning at least ``at_least`` (two decades), so the
    axis is labelled by powers of ten rather than crowded minor ticks; with room at the top for a legend."""
    v = np.concatenate([np.ravel(x) for x in values]) if values else np.empty(0)
    v = v[np.isfinite(v) & (v > 0)]
    if not len(v):  # nothing but exact zeros: any range, the panels say so
        ax.set_ylim(1e-3, 1.0)
        return
    lo, hi = float(v.min()) / 2, float(v.max()) * 4
    if hi / lo < at_least:
        grow = np.sqrt(at_least * lo / hi)
        lo, hi = lo / grow, hi * grow
    ax.set_ylim(lo, hi)


def _colours(plt: Any) -> list[str]:
    return plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _names_note(kind: str, names: list[str], picked: list[int]) -> str:
    if len(picked) == len(names):
        return ""
    return f"\nover time: {', '.join(names[k] for k in picked)} of the {len(names)} {kind}; all of them in the bars"


def _signal_panel(ax: Any, t_s: np.ndarray, subject: np.ndarray, ref: np.ndarray, picked: list[int],
                  colours: list[str], angle: bool) -> None:
    for c, k in enumerate(picked):
        colour = colours[c % len(colours)]
        for y, style in ((ref[:, k], _REF_STYLE), (subject[:, k], _SUBJECT_STYLE)):
            tt, yy = envelope(t_s, y)
            if angle:
                tt, yy = break_wraps(tt, yy)
            ax.plot(tt, yy, "-", color=colour, **style)


def _error_panel(ax: Any, t_s: np.ndarray, error: np.ndarray, picked: list[int], colours: list[str],
                 unit: str) -> np.ndarray:
    """The binned |error| of the picked items on a log scale; returns the plotted values."""
    drawn = []
    for c, k in enumerate(picked):
        tt, yy = binned_max(t_s, np.abs(error[:, k]))
        _log_positive(ax, tt, yy, color=colours[c % len(colours)], lw=1.0, zorder=3 + len(picked) - c)
        drawn.append(yy)
    ax.set_yscale("log")
    if not any((y > 0).any() for y in drawn):
        ax.text(0.5, 0.5, "exactly 0 at every frame", transform=ax.transAxes, ha="center", va="center")
    ax.set_ylabel(f"|error| ({unit}), largest per bin")
    return np.concatenate(drawn) if drawn else np.empty(0)


def _bars_panel(ax: Any, names: list[str], stats: list[dict], unit: str, tolerance: float | None) -> None:
    x = np.arange(len(names))
    mae = np.array([s["mae"] for s in stats])
    top = np.array([s["max"] for s in stats])
    for offset, values, colour, label in ((-0.2, mae, _MAE_COLOUR, "MAE"), (0.2, top, _MAX_COLOUR, "max")):
        drawn = values > 0  # exact zeros have no bar on a log scale (marked below)
        ax.bar(x[drawn] + offset, values[drawn], 0.4, color=colour, label=label)
    ax.set_yscale("log")
    _bars_limits(ax, np.concatenate([mae, top]), tolerance)  # the figure then sets one range for the row
    if tolerance is not None:
        ax.axhline(tolerance, color="#d62728", lw=1.2, ls="--", label=f"--check tolerance {tolerance:g}")
    for i in np.flatnonzero(top == 0):  # exact zeros cannot be drawn on a log scale: say so
        ax.annotate("0", (x[i], 0.02), xycoords=("data", "axes fraction"), ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x)
    crowded = len(names) > 10
    ax.set_xticklabels(names, fontsize=7 if crowded else 9,
                       rotation=90 if crowded and max(map(len, names)) > 2 else 0)
    ax.set_xlim(-0.7, len(names) - 0.3)
    ax.set_ylabel(f"|error| ({unit})")
    ax.legend(fontsize=7, loc="upper left", ncol=3)


def _bars_limits(ax: Any, values: np.ndarray, tolerance: float | None) -> None:
    """Log limits from below the smallest bar to above the highest bar and the tolerance (legend room)."""
    positive = values[values > 0]
    if len(positive):
        ax.set_ylim(float(positive.min()) / 4, max(float(positive.max()), tolerance or 0.0) * 30)
    else:  # every error exactly 0: a range around the tolerance (or 1), the zeros are marked
        ax.set_ylim((tolerance or 1.0) * 1e-3, (tolerance or 1.0) * 30)


def _legend(fig: Any, plt: Any, names: list[str], picked: list[int], labels: tuple[str, str]) -> None:
    from matplotlib.lines import Line2D

    colours = _colours(plt)
    handles = [Line2D([], [], color=colours[c % len(colours)], lw=2.5, label=names[k]) for c, k in enumerate(picked)]
    handles += [Line2D([], [], color="0.3", label=f"{labels[1]} (thick, pale)", **{**_REF_STYLE, "alpha": 0.35}),
                Line2D([], [], color="0.1", label=f"{labels[0]} (thin, on top)", **_SUBJECT_STYLE)]
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.94), ncol=len(handles), fontsize=9,
               frameon=False)


def _table_figure(plt: Any, t_s: np.ndarray, columns: list[dict], names: list[str], stats_names: list[str],
                  labels: tuple[str, str], title: str, kind: str, note: str, tolerance: float | None) -> Any:
    """Signals (row 1), error over time (row 2) and per-item bars (row 3), one column per quantity.

    columns: dicts with ``title``, ``unit``, ``key`` (report.json statistic), ``subject`` and ``ref``
    (T, k) or None (no signal row: the key panel goes there), ``error`` (T, k) signed or absolute,
    ``angle`` (wrap the signals), ``stats`` (one report.json statistic per item of ``stats_names``).
    """
    count = len(columns)
    fig, axes = plt.subplots(3, count, figsize=(max(4.7 * count, 12.0), 11.0), squeeze=False,
                             gridspec_kw={"height_ratios": (1.0, 1.0, 0.9)})
    colours = _colours(plt)
    picked = chosen(len(names))
    drawn: list[np.ndarray] = []
    for c, col in enumerate(columns):
        top, middle, bottom = axes[:, c]
        top.set_label(f"signal:{col['key']}")
        middle.set_label(f"error:{col['key']}")
        bottom.set_label(f"bars:{col['key']}")
        if col["subject"] is None:
            top.axis("off")
            top.text(0.02, 0.95, col["note"], transform=top.transAxes, va="top", ha="left", fontsize=9, wrap=True)
        else:
            _signal_panel(top, t_s, col["subject"], col["ref"], picked, colours, col["angle"])
            top.set_title(col["title"])
            top.set_ylabel(f"{col['title'].split(' (')[0]} ({col['unit']})")
            if col["angle"] and np.nanmax(np.abs(col["ref"])) > 120:
                top.set_ylim(-185, 185)
                top.set_yticks([-180, -90, 0, 90, 180])
        drawn.append(_error_panel(middle, t_s, col["error"], picked, colours, col["unit"]))
        middle.set_title(f"|error| of {col['title']}")
        middle.set_xlabel("t (s)")
        _bars_panel(bottom, stats_names, col["stats"], col["unit"], tolerance)
        bottom.set_title(f"{col['title']}: MAE and max per {kind[:-1] if kind != 'bodies' else 'body'}")
        for ax in (top, middle):
            ax.grid(True, alpha=0.3, which="major")
        bottom.grid(True, axis="y", alpha=0.3)
        if c:
            axes[0, c].sharex(axes[0, 0])
            middle.sharex(axes[1, 0])
    for c in range(1, count):  # one log scale across a row (one unit): errors compare at a glance
        axes[1, c].sharey(axes[1, 0])
        axes[2, c].sharey(axes[2, 0])
    bars = [np.array([[s["mae"], s["max"]] for s in col["stats"]]) for col in columns]
    _bars_limits(axes[2, 0], np.concatenate(bars), tolerance)
    _decades(axes[1, 0], drawn)
    _legend(fig, plt, names, picked, labels)
    fig.suptitle(f"{title}{note}", y=0.99, va="top", fontsize=12)
    width = fig.get_figwidth()
    fig.subplots_adjust(left=0.85 / width, right=1 - 0.2 / width, bottom=0.07, top=0.885, wspace=0.3, hspace=0.42)
    return fig


def _tolerances(key: str, comparison: dict) -> tuple[float | None, float | None]:
    a = comparison.get("agreement") if key == "hil" else None
    return (a["tolerance_mm"], a["tolerance_deg"]) if a else (None, None)


def _joints_figure(plt, t_s, subject, ref, comparison, labels, title, tolerances):
    n = subject.joint_deg.shape[1]
    names = [f"joint {j}" for j in range(1, n + 1)]
    columns = []
    for a, axis in enumerate("xy"):
        key = f"theta_{axis}_deg"
        columns.append({"title": rf"$\theta_{{j{axis}}}$", "unit": "deg", "key": key, "angle": True,
                        "subject": subject.joint_deg[:, :, a], "ref": ref.joint_deg[:, :, a],
                        "error": wrap_deg(subject.joint_deg[:, :, a] - ref.joint_deg[:, :, a]),
                        "stats": [r[key] for r in comparison["joints"]]})
    picked = chosen(n)
    return _table_figure(plt, t_s, columns, names, [str(j) for j in range(1, n + 1)], labels,
                         f"{title}: joint angles (Fig. 8)", "joints", _names_note("joints", names, picked),
                         tolerances[1])


def _body_names(n: int) -> list[str]:
    return [f"P{j}" for j in range(1, n + 1)] + ["G"]


def _positions_figure(plt, t_s, subject, ref, comparison, labels, title, tolerances):
    n = subject.joint_deg.shape[1]
    names = [f"P{j}" for j in range(1, n + 1)]
    d = subject.xyz_mm - ref.xyz_mm
    columns = [{"title": f"$P_{{j{axis}}}$", "unit": "mm", "key": f"{axis}_mm", "angle": False,
                "subject": subject.xyz_mm[:, :-1, a], "ref": ref.xyz_mm[:, :-1, a], "error": d[:, :-1, a],
                "stats": [r[f"{axis}_mm"] for r in comparison["bodies"]]} for a, axis in enumerate("xyz")]
    columns.append({"title": r"$|\Delta P_j|$", "unit": "mm", "key": "distance_mm", "angle": False,
                    "subject": None, "ref": None, "error": np.sqrt(np.sum(d[:, :-1] ** 2, axis=-1)),
                    "stats": [r["distance_mm"] for r in comparison["bodies"]],
                    "note": "|ΔP|: the length of the position error\nvector, √(Δx² + Δy² + Δz²).\n\n"
                            "Row 2: the largest |error| of each of\n"
                            f"{ERROR_BINS} time bins, log scale.\n"
                            "Row 3: every body P1..Pn and G\n(the numbers of report.json)."})
    tol = tolerances[0]
    return _table_figure(plt, t_s, columns, names, _body_names(n), labels, f"{title}: platform positions (Fig. 9)",
                         "bodies", _names_note("platforms", names, chosen(n)), tol)


def _orientations_figure(plt, t_s, subject, ref, comparison, labels, title, tolerances):
    n = subject.joint_deg.shape[1]
    names = [f"P{j}" for j in range(1, n + 1)]
    columns = [{"title": f"$P_{{j\\{greek}}}$ ({name})", "unit": "deg", "key": f"{name}_deg", "angle": True,
                "subject": subject.rpy_deg[:, :-1, a], "ref": ref.rpy_deg[:, :-1, a],
                "error": wrap_deg(subject.rpy_deg[:, :-1, a] - ref.rpy_deg[:, :-1, a]),
                "stats": [r[f"{name}_deg"] for r in comparison["bodies"]]}
               for a, (greek, name) in enumerate((("alpha", "roll"), ("beta", "pitch"), ("gamma", "yaw")))]
    columns.append({"title": "rotation angle", "unit": "deg", "key": "rotation_deg", "angle": False,
                    "subject": None, "ref": None,
                    "error": rotation_angle_deg(subject.p0_from_body[:, :-1], ref.p0_from_body[:, :-1]),
                    "stats": [r["rotation_deg"] for r in comparison["bodies"]],
                    "note": "Rotation angle: the angle of the rotation\nbetween the two orientations "
                            "(no\nconvention, no gimbal lock): the\norientation error to read.\n\n"
                            "Roll and yaw differences grow near\npitch ±90° (gimbal lock), where only\n"
                            "their sum or difference is defined.\n\n"
                            f"Row 2: the largest |error| of each of\n{ERROR_BINS} time bins, log scale, "
                            "one\nscale for the whole row.\nRow 3: every body P1..Pn and G."})
    return _table_figure(plt, t_s, columns, names, _body_names(n), labels,
                         f"{title}: platform orientations (Fig. 11)", "bodies",
                         _names_note("platforms", names, chosen(n)), tolerances[1])


def _g_figure(plt, t_s, subject, ref, comparison, labels, title, tolerances):
    fig = plt.figure(figsize=(15.0, 8.0))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.15, 1.0))
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    ax3.set_label("trajectory")
    gs, gr = subject.xyz_mm[:, -1], ref.xyz_mm[:, -1]
    idx = np.unique(np.linspace(0, len(gs) - 1, min(len(gs), MAX_PLOT_POINTS)).astype(int))
    ax3.plot(gr[idx, 0], gr[idx, 1], gr[idx, 2], "-", color="#1f77b4", label=f"{labels[1]} (thick, pale)",
             **_REF_STYLE)
    ax3.plot(gs[idx, 0], gs[idx, 1], gs[idx, 2], "-", color="#1f77b4", label=f"{labels[0]} (thin)",
             **_SUBJECT_STYLE)
    ax3.scatter(*gr[0], color="green", s=30, label="start", zorder=5)
    ax3.scatter(*gr[-1], color="red", s=30, label="end", zorder=5)
    ax3.set_xlabel("G x (mm)")
    ax3.set_ylabel("G y (mm)")
    ax3.set_zlabel("G z (mm)")
    ax3.set_title("trajectory of G in P0")
    ax3.legend(fontsize=8, loc="upper left")
    d = gs - gr
    ax = fig.add_subplot(grid[0, 1])
    ax.set_label("error:g_position")
    drawn = []
    for a, (axis, colour) in enumerate(zip("xyz", ("#1f77b4", "#ff7f0e", "#2ca02c"))):
        drawn.append(binned_max(t_s, np.abs(d[:, a])))
        _log_positive(ax, *drawn[-1], color=colour, lw=0.9, label=f"|Δ{axis}|")
    drawn.append(binned_max(t_s, np.sqrt(np.sum(d ** 2, axis=1))))
    _log_positive(ax, *drawn[-1], color="black", lw=1.6, label="|ΔG|")
    ax.set_yscale("log")
    _decades(ax, [y for _, y in drawn] + ([np.array([tolerances[0]])] if tolerances[0] else []))
    if tolerances[0] is not None:
        ax.axhline(tolerances[0], color="#d62728", lw=1.2, ls="--", label=f"tolerance {tolerances[0]:g} mm")
    ax.set_ylabel("|error| (mm), largest per bin")
    ax.set_title("position error of G")
    ax.legend(fontsize=8, ncol=5, loc="upper left")
    ax2 = fig.add_subplot(grid[1, 1], sharex=ax)
    ax2.set_label("error:g_rotation")
    rotation = binned_max(t_s, rotation_angle_deg(subject.p0_from_body[:, -1], ref.p0_from_body[:, -1]))
    _log_positive(ax2, *rotation, color="black", lw=1.2, label="rotation angle")
    ax2.set_yscale("log")
    _decades(ax2, [rotation[1]] + ([np.array([tolerances[1]])] if tolerances[1] else []))
    if tolerances[1] is not None:
        ax2.axhline(tolerances[1], color="#d62728", lw=1.2, ls="--", label=f"tolerance {tolerances[1]:g} deg")
    ax2.set_ylabel("|error| (deg), largest per bin")
    ax2.set_xlabel("t (s)")
    ax2.set_title("orientation error of G (rotation angle between the two orientations)")
    ax2.legend(fontsize=8, loc="upper left")
    for a in (ax, ax2):
        a.grid(True, alpha=0.3)
    g = next(r for r in comparison["bodies"] if r["body"] == "g")
    fig.suptitle(f"{title}: end-effector point G (Fig. 10). |ΔG| MAE {_num(g['distance_mm']['mae'])} mm, "
                 f"max {_num(g['distance_mm']['max'])} mm; rotation MAE {_num(g['rotation_deg']['mae'])} deg, "
                 f"max {_num(g['rotation_deg']['max'])} deg")
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.08, top=0.9, wspace=0.12, hspace=0.3)
    return fig


_FIGURES = {"joints": _joints_figure, "positions": _positions_figure, "orientations": _orientations_figure,
            "g": _g_figure}


def make_figure(kind: str, key: str, t_s: np.ndarray, subject: Any, ref: Any, comparison: dict) -> Any:
    """The matplotlib Figure ``kind`` (one of FIGURE_KINDS) of comparison ``key`` ("hil" | "accuracy")."""
    title, *labels = TITLES[key]
    return _FIGURES[kind](_plt(), t_s, subject, ref, comparison, tuple(labels), title, _tolerances(key, comparison))


def write_figures(directory: Path, t_s: np.ndarray, series: dict[str, tuple[Any, Any]], comparisons: dict[str, dict],
                  step: Any = None) -> dict:
    """Write the PNG figures of each comparison into ``directory``; returns {comparison: {kind: file name}}.

    series: {"hil" | "accuracy": (subject Series, reference Series)}; comparisons: the same keys, the
    report.json comparisons (their statistics are the bars); step(1) is called after each figure.
    """
    plt = _plt()
    out: dict[str, dict[str, str]] = {}
    for key, (subject, ref) in series.items():
        out[key] = {}
        for kind in FIGURE_KINDS:
            name = f"{key}_{kind}.png"
            fig = make_figure(kind, key, t_s, subject, ref, comparisons[key])
            try:
                fig.savefig(directory / name, dpi=100, metadata={"Software": None})
            finally:
                plt.close(fig)
            out[key][kind] = name
            if step is not None:
                step(1)
    return out


# ---- HTML ----

def _num(v: float | None, kind: str = "error") -> str:
    if v is None:
        return ""
    if kind == "range":
        return f"{v:.1f}"
    if v == 0:
        return "0"
    return f"{v:.3g}" if 1e-3 <= abs(v) < 1e4 else f"{v:.2e}"


def _table(header: list[tuple[str, list[str]]], first: str, rows: list[tuple[str, list[str]]]) -> str:
    top = [f'<th rowspan="2">{_html.escape(first)}</th>']
    sub = []
    for group, cols in header:
        top.append(f'<th colspan="{len(cols)}">{group}</th>')
        sub += [f"<th>{c}</th>" for c in cols]
    body = "".join(f"<tr><th>{_html.escape(name)}</th>{''.join(f'<td>{c}</td>' for c in cells)}</tr>"
                   for name, cells in rows)
    return (f"<table><thead><tr>{''.join(top)}</tr><tr>{''.join(sub)}</tr></thead>"
            f"<tbody>{body}</tbody></table>")


def _stat_cells(s: dict, with_range: bool = True) -> list[str]:
    cells = [_num(s["mae"]), _num(s["max"])]
    return cells + ([_num(s.get("range"), "range")] if with_range else [])


def _tables(c: dict) -> str:
    joint_rows = [(str(r["joint"]), _stat_cells(r["theta_x_deg"]) + _stat_cells(r["theta_y_deg"])) for r in c["joints"]]
    stat = ["MAE", "max", "range"]
    joints = _table([("&theta;<sub>x</sub> (deg)", stat), ("&theta;<sub>y</sub> (deg)", stat)], "joint", joint_rows)
    pos_rows = [(r["body"].upper(), _stat_cells(r["x_mm"]) + _stat_cells(r["y_mm"]) + _stat_cells(r["z_mm"])
                 + _stat_cells(r["distance_mm"], False)) for r in c["bodies"]]
    positions = _table([("x (mm)", stat), ("y (mm)", stat), ("z (mm)", stat), ("|&Delta;P| (mm)", ["MAE", "max"])],
                       "body", pos_rows)
    rot_rows = [(r["body"].upper(), _stat_cells(r["roll_deg"]) + _stat_cells(r["pitch_deg"]) + _stat_cells(r["yaw_deg"])
                 + _stat_cells(r["rotation_deg"], False)) for r in c["bodies"]]
    orientations = _table([("&alpha; roll (deg)", stat), ("&beta; pitch (deg)", stat), ("&gamma; yaw (deg)", stat),
                           ("rotation (deg)", ["MAE", "max"])], "body", rot_rows)
    return (f"<h3>Joint angles</h3>{joints}<h3>Positions</h3>{positions}"
            f"<h3>Orientations</h3>{orientations}")


def _summary(c: dict) -> str:
    s = c["summary"]
    j, p, r, o = (s["max_joint_error_deg"], s["max_position_error_mm"], s["max_rotation_error_deg"],
                  s["max_euler_error_deg"])
    euler = (f"Euler angles (roll, pitch, yaw) differ by up to {_num(o['value'])} deg on {o['body'].upper()} "
             f"({_html.escape(o['quantity'])}, at a reference pitch of {o['reference_pitch_deg']:.1f} deg")
    if abs(o["reference_pitch_deg"]) >= GIMBAL_NOTE_PITCH_DEG:
        euler += ": near gimbal lock, where roll and yaw are ill-defined"
    items = [
        f"largest joint-angle error: <b>{_num(j['value'])} deg</b> on joint {j['joint']} "
        f"({_html.escape(j['quantity'])})",
        f"largest position error: <b>{_num(p['value'])} mm</b> on {p['body'].upper()} ({_html.escape(p['quantity'])})",
        f"largest orientation error: <b>{_num(r['value'])} deg</b> on {r['body'].upper()} (the angle of the "
        f"rotation between the two orientations); {euler})",
    ]
    if "agreement" in c:
        a = c["agreement"]
        verdict = "within" if a["within_tolerance"] else "<b>not</b> within"
        items.append(f"agreement {verdict} the tolerances {a['tolerance_mm']:g} mm and {a['tolerance_deg']:g} deg")
    last = c["bodies"][-2]  # Pn, the paper's P4
    items.append(f"{last['body'].upper()}, the last platform (the paper reports P4 of its 4 modules): MAE x {_num(last['x_mm']['mae'])} mm at a variation "
                 f"of {_num(last['x_mm']['range'], 'range')} mm, y {_num(last['y_mm']['mae'])} mm at "
                 f"{_num(last['y_mm']['range'], 'range')} mm, z {_num(last['z_mm']['mae'])} mm at "
                 f"{_num(last['z_mm']['range'], 'range')} mm")
    return "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>"


def _image(directory: Path, name: str, caption: str) -> str:
    data = base64.b64encode((directory / name).read_bytes()).decode("ascii")
    return (f'<figure><img alt="{_html.escape(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_html.escape(caption)} ({_html.escape(name)})</figcaption></figure>")


_CAPTIONS = {"joints": "joint angles theta_x, theta_y (reference thick and pale, subject thin on top), their "
                       "absolute errors over time (log scale) and MAE and max per joint (paper Fig. 8)",
             "positions": "platform positions P_jx, P_jy, P_jz, their absolute errors and |dP| over time (log "
                          "scale) and MAE and max per body (paper Fig. 9)",
             "orientations": "platform orientations P_j alpha, beta, gamma (roll, pitch, yaw), their wrapped "
                             "absolute errors and the rotation angle between the orientations over time (log "
                             "scale) and MAE and max per body (paper Fig. 11)",
             "g": "3D trajectory of G, its position error and its rotation-angle error over time (log scale; "
                  "paper Fig. 10)"}

_STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1400px; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 2px 6px; text-align: right; }
thead th { background: #eee; text-align: center; }
tbody th { background: #f6f6f6; }
figure { margin: 1em 0; } img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #555; }
code { background: #f3f3f3; padding: 0 3px; }
"""


def html(result: dict, directory: Path) -> str:
    """The report page: inputs, summaries, tables and the embedded figures."""
    e = _html.escape
    robot, inputs, frames = result["robot"], result["inputs"], result["frames"]
    if len(set(robot["d1_mm"])) == 1 and len(set(robot["d2_mm"])) == 1:
        lengths = f"d1 {robot['d1_mm'][0]:g} mm, d2 {robot['d2_mm'][0]:g} mm"
    else:
        lengths = "d1/d2 " + ", ".join(f"{a:g}/{b:g}" for a, b in zip(robot["d1_mm"], robot["d2_mm"])) + " mm"
    rows = ", ".join(f"{k} {v}" for k, v in frames["rows"].items())
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>snakesense validate hil: {e(robot['name'])}</title><style>{_STYLE}</style></head><body>",
        f"<h1>HIL validation: {e(robot['name'])}</h1>",
        "<p>The paper's hardware-in-the-loop method (Section 4.1): snakesense's algorithm and an independent "
        "virtual model of the robot read the same sensor data; their difference measures the implementation. "
        "With ground truth, the estimate's error measures the accuracy under sensor noise. "
        "Schema and meaning of every number: docs/validation.md.</p>",
        "<table><tbody>",
        f"<tr><th>robot</th><td>{e(robot['file'])}: {robot['modules']} modules, {e(lengths)}, joint order "
        f"{e(robot['joint_order'])}, tool {e(str(robot['tool']['xyz_mm']))} mm</td></tr>",
        f"<tr><th>input</th><td>{e(inputs['angles'])} ({e(inputs['angles_kind'])})</td></tr>",
        f"<tr><th>algorithm</th><td>{e(result['algorithm']['description'])}</td></tr>",
        f"<tr><th>virtual model</th><td>{e(result['virtual_model']['description'])} (Pinocchio "
        f"{e(str(result['virtual_model'].get('pinocchio_version')))})</td></tr>",
        f"<tr><th>truth</th><td>{e(inputs['truth'] or 'none')}</td></tr>",
        f"<tr><th>frames</th><td>rows: {e(rows)}; t_s {frames['t_first_s']:g} .. {frames['t_last_s']:g}</td></tr>",
        f"<tr><th>command</th><td><code>{e(' '.join(result['command'] or []))}</code></td></tr>",
        f"<tr><th>version</th><td>snakesense {e(result['snakesense_version'])}, schema {e(result['schema'])}</td></tr>",
        "</tbody></table>",
        "<p>MAE: mean absolute error; max: largest absolute error; range: variation (max &minus; min) of the "
        "reference signal, for angles the shortest arc that holds every value (at most 360&deg;); angle errors "
        "wrapped to (&minus;180&deg;, 180&deg;]; rotation: the angle of the rotation between the two orientations "
        "(convention-free, the orientation error to trust: Euler-angle errors can be far larger near pitch "
        "&plusmn;90&deg;).</p>",
    ]
    for key in ("hil", "accuracy"):
        c = result.get(key)
        if not c:
            continue
        parts.append(f"<h2>{e(TITLES[key][0])}</h2>")
        parts.append(f"<p>subject: {e(c['subject'])}; reference: {e(c['reference'])}</p>")
        parts.append(_summary(c))
        parts.append(_tables(c))
        for kind in FIGURE_KINDS:
            parts.append(_image(directory, result["figures"][key][kind], _CAPTIONS[kind]))
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
