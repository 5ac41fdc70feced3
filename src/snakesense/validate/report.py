"""Figures (PNG, matplotlib Agg) and the self-contained HTML page of a ``validate hil`` report.

Figures follow the paper's Figs. 8-11: the algorithm (solid) against the reference (dashed:
the virtual model, or the truth), one colour per joint or platform, and below each signal
its absolute error. Long inputs are drawn through a min/max envelope of at most
``MAX_PLOT_POINTS`` points per line, so peaks stay visible. report.html embeds the PNGs as
base64 data URIs and has no external resources.
"""

from __future__ import annotations

import base64
import html as _html
from pathlib import Path
from typing import Any

import numpy as np

MAX_PLOT_POINTS = 4000
TITLES = {"hil": ("Algorithm vs virtual model (HIL)", "snakesense", "virtual model"),
          "accuracy": ("Estimate vs truth (accuracy)", "estimate", "truth")}
FIGURE_KINDS = ("joints", "positions", "orientations", "g")
GIMBAL_NOTE_PITCH_DEG = 80.0  # |pitch| from which the page calls an Euler error a gimbal-lock one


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


def _wrap(d: np.ndarray) -> np.ndarray:
    return (d + 180.0) % 360.0 - 180.0


def _pair_plot(plt: Any, t_s: np.ndarray, rows: list[tuple[str, str, np.ndarray, np.ndarray, bool]],
               names: list[str], labels: tuple[str, str], title: str) -> Any:
    """A figure with one column per row spec: the signals (solid vs dashed) above their absolute errors.

    rows: (signal label, unit, subject (T, k), reference (T, k), angle?) for k curves named ``names``.
    """
    fig, axes = plt.subplots(2, len(rows), figsize=(5.2 * len(rows), 7.0), sharex=True, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for c, (what, unit, subject, ref, angle) in enumerate(rows):
        top, bottom = axes[0, c], axes[1, c]
        for k, name in enumerate(names):
            colour = colours[k % len(colours)]
            top.plot(*envelope(t_s, subject[:, k]), "-", color=colour, lw=1.2, label=f"{name} {labels[0]}")
            top.plot(*envelope(t_s, ref[:, k]), "--", color=colour, lw=1.2, label=f"{name} {labels[1]}")
            error = np.abs(_wrap(subject[:, k] - ref[:, k]) if angle else subject[:, k] - ref[:, k])
            bottom.plot(*envelope(t_s, error), "-", color=colour, lw=1.0, label=name,
                        zorder=2 + len(names) - k)  # the first (usually smallest) on top
        short = what.split(" (")[0]
        top.set_title(what)
        top.set_ylabel(f"{short} ({unit})")
        bottom.set_title(f"absolute error of {what}")
        bottom.set_ylabel(f"|error| ({unit})")
        bottom.set_xlabel("t (s)")
        bottom.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2, loc="best")
    axes[1, 0].legend(fontsize=7, ncol=2, loc="best")
    fig.suptitle(f"{title}: solid {labels[0]}, dashed {labels[1]}")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.08, top=0.89, wspace=0.28, hspace=0.28)  # tight_layout: 2x slower
    return fig


def _g_plot(plt: Any, t_s: np.ndarray, subject: Any, ref: Any, labels: tuple[str, str], title: str) -> Any:
    fig = plt.figure(figsize=(12.0, 7.0))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.3, 1.0))
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    gs, gr = subject.xyz_mm[:, -1], ref.xyz_mm[:, -1]
    for g, style, label in ((gs, "-", labels[0]), (gr, "--", labels[1])):
        idx = np.unique(np.linspace(0, len(g) - 1, min(len(g), MAX_PLOT_POINTS)).astype(int))
        ax3.plot(g[idx, 0], g[idx, 1], g[idx, 2], style, lw=1.2, label=label)
    ax3.scatter(*gr[0], color="green", s=25, label="start")
    ax3.scatter(*gr[-1], color="red", s=25, label="end")
    ax3.set_xlabel("G x (mm)")
    ax3.set_ylabel("G y (mm)")
    ax3.set_zlabel("G z (mm)")
    ax3.set_title("trajectory of G in P0")
    ax3.legend(fontsize=8)
    for a, axis in enumerate("xyz"):
        ax = fig.add_subplot(grid[a, 1])
        ax.plot(*envelope(t_s, np.abs(gs[:, a] - gr[:, a])), "-", lw=1.0)
        ax.set_ylabel(f"|error G {axis}| (mm)")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
        ax.grid(True, alpha=0.3)
        if a == 2:
            ax.set_xlabel("t (s)")
    fig.suptitle(f"{title}: end-effector point G (solid {labels[0]}, dashed {labels[1]})")
    fig.subplots_adjust(left=0.02, right=0.97, bottom=0.08, top=0.9, wspace=0.15, hspace=0.35)
    return fig


def write_figures(directory: Path, t_s: np.ndarray, series: dict[str, tuple[Any, Any]], modules: int,
                  step: Any = None) -> dict:
    """Write the PNG figures of each comparison into ``directory``; returns {comparison: {kind: file name}}.

    series: {"hil" | "accuracy": (subject Series, reference Series)}; step(1) is called after each figure.
    """
    plt = _plt()
    joints = [f"joint {j}" for j in range(1, modules + 1)]
    platforms = [f"P{j}" for j in range(1, modules + 1)]
    out: dict[str, dict[str, str]] = {}
    for key, (subject, ref) in series.items():
        title, *labels = TITLES[key]
        labels = tuple(labels)
        figures = {  # each made only when it is saved
            "joints": lambda: _pair_plot(plt, t_s, [
                (r"$\theta_{jx}$", "deg", subject.joint_deg[:, :, 0], ref.joint_deg[:, :, 0], True),
                (r"$\theta_{jy}$", "deg", subject.joint_deg[:, :, 1], ref.joint_deg[:, :, 1], True)],
                joints, labels, f"{title}: joint angles (Fig. 8)"),
            "positions": lambda: _pair_plot(plt, t_s, [
                (f"$P_{{j{axis}}}$", "mm", subject.xyz_mm[:, :-1, a], ref.xyz_mm[:, :-1, a], False)
                for a, axis in enumerate("xyz")], platforms, labels, f"{title}: platform positions (Fig. 9)"),
            "orientations": lambda: _pair_plot(plt, t_s, [
                (f"$P_{{j\\{greek}}}$ ({name})", "deg", subject.rpy_deg[:, :-1, a], ref.rpy_deg[:, :-1, a], True)
                for a, (greek, name) in enumerate((("alpha", "roll"), ("beta", "pitch"), ("gamma", "yaw")))],
                platforms, labels, f"{title}: platform orientations (Fig. 11)"),
            "g": lambda: _g_plot(plt, t_s, subject, ref, labels, f"{title} (Fig. 10)"),
        }
        out[key] = {}
        for kind in FIGURE_KINDS:
            name = f"{key}_{kind}.png"
            fig = figures[kind]()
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


_CAPTIONS = {"joints": "joint angles theta_x, theta_y and their absolute errors (paper Fig. 8)",
             "positions": "platform positions P_jx, P_jy, P_jz and absolute errors (paper Fig. 9)",
             "orientations": "platform orientations P_j alpha, beta, gamma and absolute errors (paper Fig. 11)",
             "g": "3D trajectory of G and its absolute position errors (paper Fig. 10)"}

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
