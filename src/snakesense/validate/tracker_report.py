"""Figures (PNG, matplotlib Agg) and the self-contained HTML page of a ``validate tracker`` report.

Figures follow the paper's Figs. 12-13: each coordinate of G over time, the tracker in red and
snakesense in blue, and below each its error snakesense - tracker; a third figure shows the time
alignment and the registration's residual. Long series are drawn through the min/max envelope
of snakesense.validate.report (peaks stay visible); gaps in the comparison stay gaps.
"""

from __future__ import annotations

import base64
import html as _html
from pathlib import Path
from typing import Any

import numpy as np

from .hil import rotation_angle_deg
from .report import _STYLE, _image, _plt, envelope

FIGURES = ("position", "orientation", "alignment")
TRACKER_COLOUR, ROBOT_COLOUR = "tab:red", "tab:blue"
_CAPTIONS = {
    "position": "position of the end effector G: x, y, z from the tracker (red) and snakesense (blue), and the error "
                "snakesense - tracker (paper Fig. 12)",
    "orientation": "orientation of G: roll, pitch, yaw (alpha, beta, gamma) from the tracker (red) and snakesense "
                   "(blue), and the error (paper Fig. 13)",
    "alignment": "time alignment (cross-correlation of the motion features, the features aligned) and the "
                 "registration residual over time",
}


def _segments(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) through the envelope, with NaN breaks where the samples leave a gap (> 3 median steps)."""
    if len(t) < 2:
        return t, y
    breaks = np.flatnonzero(np.diff(t) > 3.0 * np.median(np.diff(t))) + 1
    tt, yy = [], []
    for lo, hi in zip(np.r_[0, breaks], np.r_[breaks, len(t)]):
        a, b = envelope(t[lo:hi], y[lo:hi])
        tt += [a, [np.nan]]
        yy += [b, [np.nan]]
    return np.concatenate(tt), np.concatenate(yy)


def _unwrap_like(reference: np.ndarray, other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both angle series unwrapped, the second moved by whole turns to lie near the first."""
    ref = np.unwrap(reference, period=360.0)
    oth = np.unwrap(other, period=360.0)
    oth = oth + 360.0 * np.round((ref - oth) / 360.0)
    return ref, oth


def _coordinate_figure(plt: Any, comp: Any, result: dict, kind: str) -> Any:
    if kind == "position":
        rows = [(f"$G_{axis}$", "mm", comp.tracker_xyz[:, a], comp.robot_xyz[:, a], f"g_{axis}_mm")
                for a, axis in enumerate("xyz")]
        title = "End-effector position: tracker (red) vs snakesense (blue) (paper Fig. 12)"
    else:
        rows = []
        for a, (greek, name) in enumerate((("alpha", "roll"), ("beta", "pitch"), ("gamma", "yaw"))):
            ref, sub = _unwrap_like(comp.tracker_rpy[:, a], comp.robot_rpy[:, a])
            rows.append((f"$G_\\{greek}$ ({name})", "deg", ref, sub, f"g_{name}_deg"))
        title = "End-effector orientation: tracker (red) vs snakesense (blue) (paper Fig. 13)"
    fig, axes = plt.subplots(2, 3, figsize=(16.0, 7.5), sharex=True, gridspec_kw={"height_ratios": (2.0, 1.0)})
    t = comp.t_s
    for c, (what, unit, ref, sub, key) in enumerate(rows):
        top, bottom = axes[0, c], axes[1, c]
        stat = result["metrics"][key]
        top.plot(*_segments(t, ref), "-", color=TRACKER_COLOUR, lw=2.6, label="tracker")
        top.plot(*_segments(t, sub), "-", color=ROBOT_COLOUR, lw=1.0, label="snakesense")
        top.set_title(f"{what}: range {stat['range']:.1f} {unit}")
        top.set_ylabel(f"{what} ({unit})")
        error = sub - ref if unit == "mm" else (sub - ref + 180.0) % 360.0 - 180.0
        bottom.axhline(0.0, color="0.6", lw=0.8)
        bottom.plot(*_segments(t, error), "-", color="0.25", lw=0.8)
        bottom.set_title(f"error snakesense - tracker: MAE {stat['mae']:.3g} {unit}, RMSE {stat['rmse']:.3g}, "
                         f"max {stat['max']:.3g}", fontsize=10)
        bottom.set_ylabel(f"error ({unit})")
        bottom.set_xlabel("t (s, robot clock)")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=9)
    fig.suptitle(title)
    fig.subplots_adjust(left=0.06, right=0.985, bottom=0.08, top=0.9, wspace=0.25, hspace=0.3)
    return fig


def _alignment_figure(plt: Any, comp: Any, result: dict, alignment: dict, fit: Any) -> Any:
    windows = alignment.get("windows")
    rows = 3 if windows else 2
    fig, axes = plt.subplots(rows, 2, figsize=(15.0, 4.0 * rows))
    coarse = alignment.get("coarse")
    ax = axes[0, 0]
    if coarse is not None:
        lags, corr = coarse["lags_s"], coarse["correlation"]
        ok = np.isfinite(corr)
        ax.plot(lags[ok], corr[ok], "-", color="0.3", lw=1.0)
        ax.axvline(result["time_offset_s"], color=TRACKER_COLOUR, lw=1.0,
                   label=f"fitted offset {result['time_offset_s'] * 1000:+.1f} ms")
        ax.set_title(f"cross-correlation of the motion features: peak {coarse['peak']:.2f} at "
                     f"{coarse['offset_s'] * 1000:+.0f} ms")
        ax.set_xlabel("offset t_tracker - t_robot (s)")
        ax.set_ylabel("normalised correlation")
        ax.legend(loc="lower left", fontsize=9)
        inset = ax.inset_axes((0.62, 0.52, 0.35, 0.4))
        near = ok & (np.abs(lags - coarse["offset_s"]) < 1.0)
        inset.plot(lags[near], corr[near], ".-", color="0.3", lw=0.8, ms=3)
        inset.axvline(result["time_offset_s"], color=TRACKER_COLOUR, lw=1.0)
        inset.set_title("+- 1 s", fontsize=8)
        inset.tick_params(labelsize=7)
    else:
        ax.text(0.5, 0.5, f"time offset given: {result['time_offset_s'] * 1000:+.1f} ms", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
    ax = axes[0, 1]
    if coarse is not None:
        r0, fr = coarse["robot_features"]
        k0, fk = coarse["tracker_features"]
        tr = r0 + np.arange(len(fr)) / coarse["grid_hz"]
        tk = k0 + np.arange(len(fk)) / coarse["grid_hz"]
        lo, hi = comp.t_s[0], min(comp.t_s[-1], comp.t_s[0] + 20.0)
        sel_r = (tr >= lo) & (tr <= hi)
        tk_robot = tk - fit.offset(tk)
        sel_k = (tk_robot >= lo) & (tk_robot <= hi)
        ax.plot(tk_robot[sel_k], fk[sel_k, 0], "-", color=TRACKER_COLOUR, lw=1.6, label="tracker (probe)")
        ax.plot(tr[sel_r], fr[sel_r, 0], "-", color=ROBOT_COLOUR, lw=1.0, label="snakesense (G)")
        ax.set_title("speed, aligned (first 20 s of the comparison)")
        ax.set_xlabel("t (s, robot clock)")
        ax.set_ylabel("speed (mm/s)")
        ax.legend(loc="upper right", fontsize=9)
    else:
        ax.set_axis_off()
    ax = axes[1, 0]
    distance = np.linalg.norm(comp.robot_xyz - comp.tracker_xyz, axis=1)
    ax.plot(*_segments(comp.t_s, distance), "-", color="0.25", lw=0.8)
    ax.set_title(f"|position error| of G after registration: RMS {result['registration']['residual']['position_rms_mm']:.3g}"
                 f" mm")
    ax.set_xlabel("t (s, robot clock)")
    ax.set_ylabel("|error| (mm)")
    ax = axes[1, 1]
    rot = result["metrics"]["g_rotation_deg"]
    angle = rotation_angle_deg(comp.robot_rot, comp.tracker_rot)
    ax.plot(*_segments(comp.t_s, angle), "-", color="0.25", lw=0.8)
    ax.set_title(f"rotation between the two orientations of G: MAE {rot['mae']:.3g} deg")
    ax.set_xlabel("t (s, robot clock)")
    ax.set_ylabel("angle (deg)")
    if windows:
        gs = axes[2, 0].get_gridspec()
        for a in axes[2]:
            a.remove()
        ax = fig.add_subplot(gs[2, :])
        w = np.array([[d["t_s"], d["offset_s"]] for d in windows])
        ax.plot(w[:, 0], w[:, 1] * 1000.0, "o", color=TRACKER_COLOUR, ms=5, label="offset of each 30 s window")
        tt = np.linspace(comp.t_s[0], comp.t_s[-1], 50)
        ax.plot(tt, fit.offset(tt) * 1000.0, "-", color="0.25", lw=1.0,
                label=f"fitted: {result['time_offset_s'] * 1000:+.1f} ms at {fit.t_ref_s:.0f} s, drift "
                      f"{result['clock_drift_ppm']:+.1f} ppm")
        ax.set_title("clock offset over the recording")
        ax.set_xlabel("t (s, robot clock)")
        ax.set_ylabel("t_tracker - t_robot (ms)")
        ax.legend(loc="upper left", fontsize=9)
        ax.grid(True, alpha=0.3)
    for a in axes.ravel():
        if a.axison:
            a.grid(True, alpha=0.3)
    fig.suptitle("Time alignment and registration residual")
    fig.subplots_adjust(left=0.06, right=0.97, bottom=0.07 if rows == 2 else 0.05, top=0.91 if rows == 2 else 0.93,
                        wspace=0.22, hspace=0.35 if rows == 2 else 0.45)
    return fig


def write_figures(directory: Path, comp: Any, result: dict, alignment: dict, fit: Any, step: Any = None) -> dict:
    """Write the figures into ``directory``; returns {kind: file name}. step(1) after each."""
    plt = _plt()
    makers = {"position": lambda: _coordinate_figure(plt, comp, result, "position"),
              "orientation": lambda: _coordinate_figure(plt, comp, result, "orientation"),
              "alignment": lambda: _alignment_figure(plt, comp, result, alignment, fit)}
    out = {}
    for kind in FIGURES:
        name = f"tracker_{kind}.png"
        fig = makers[kind]()
        try:
            fig.savefig(directory / name, dpi=100, metadata={"Software": None})
        finally:
            plt.close(fig)
        out[kind] = name
        if step is not None:
            step(1)
    return out


# ---- HTML ----

def _f(v: Any, digits: int = 3) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_f(x, digits) for x in v) + "]"
    return f"{v:.{digits}g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"


def html(result: dict, directory: Path) -> str:
    """The report page: the paper-style summary, the tables and the embedded figures."""
    e = _html.escape
    m, reg, inputs = result["metrics"], result["registration"], result["inputs"]
    snake, tracker = inputs["snakesense"], inputs["tracker"]
    names = {"g_x_mm": "G<sub>x</sub>", "g_y_mm": "G<sub>y</sub>", "g_z_mm": "G<sub>z</sub>",
             "g_roll_deg": "G<sub>&alpha;</sub> (roll)", "g_pitch_deg": "G<sub>&beta;</sub> (pitch)",
             "g_yaw_deg": "G<sub>&gamma;</sub> (yaw)"}
    sentences = []
    for keys, unit in ((("g_x_mm", "g_y_mm", "g_z_mm"), "mm"), (("g_roll_deg", "g_pitch_deg", "g_yaw_deg"), "deg")):
        sentences.append("; ".join(f"for {names[k]} is {_f(m[k]['mae'])} {unit} at a range of {m[k]['range']:.1f} {unit}"
                                   for k in keys))
    drift = result["clock_drift_ppm"]
    rows = "".join(
        f"<tr><th>{names[k]}</th><td>{_f(m[k]['mae'])}</td><td>{_f(m[k]['rmse'])}</td><td>{_f(m[k]['max'])}</td>"
        f"<td>{_f(m[k]['mean'])}</td><td>{m[k]['range']:.1f}</td><td>{'mm' if k.endswith('_mm') else 'deg'}</td></tr>"
        for k in names)
    rows += "".join(
        f"<tr><th>{label}</th><td>{_f(m[k]['mae'])}</td><td>{_f(m[k]['rmse'])}</td><td>{_f(m[k]['max'])}</td>"
        f"<td></td><td></td><td>{unit}</td></tr>"
        for k, label, unit in (("g_distance_mm", "|&Delta;G| (distance)", "mm"),
                               ("g_rotation_deg", "rotation between the orientations", "deg")))
    res = reg["residual"]
    cond = reg["conditioning"]

    def pose_row(key: str, label: str) -> str:
        p = reg[key]
        std = ""
        if cond is not None:
            s = cond["std"]["tracker_from_base" if key == "tracker_from_base" else "g_from_probe"]
            std = f"<td>{_f(s['xyz_mm'], 2)}</td><td>{_f(s['rotation_deg'], 2)}</td>"
        return f"<tr><th>{label}</th><td>{_f(p['xyz_mm'], 6)}</td><td>{_f(p['rpy_deg'], 6)}</td>{std}</tr>"

    std_head = "<th>1&sigma; xyz (mm)</th><th>1&sigma; rotation (deg)</th>" if cond is not None else ""
    warnings = "".join(f"<li><b>warning:</b> {e(w)}</li>" for w in result["warnings"])
    source = (f"SHAPE.csv {e(snake['file'])}" if snake["source"] == "shape_csv" else
              f"estimator <code>{e(snake['estimator'])}</code> on {e(snake['file'])} ({e(snake['angles_kind'])})")
    figures = "".join(_image(directory, result["figures"][k], _CAPTIONS[k]) for k in FIGURES)
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>snakesense validate tracker: {e(result['robot']['name'])}</title><style>{_STYLE}</style></head><body>",
        f"<h1>End-effector pose against an external tracker: {e(result['robot']['name'])}</h1>",
        "<p>The paper's second testing method (Section 4.2, Figs. 12&ndash;13): the pose of the end effector G "
        "computed by snakesense is compared with the pose measured by an external tracker whose probe is mounted on "
        "the end effector. The two recordings are aligned in time and the tracker's frame and probe are registered "
        "to the robot's base P0 and to G by least squares over the whole trajectory; what that registration can and "
        "cannot absorb: docs/validation.md.</p>",
        f"<p><b>Result.</b> The MAE obtained {sentences[0]}. The MAE obtained {sentences[1]}. "
        f"Over {result['frames']['compared']} frames, t_s {result['frames']['t_first_s']:.2f} .. "
        f"{result['frames']['t_last_s']:.2f} s.</p>",
        f"<ul>{warnings}</ul>" if warnings else "",
        "<h2>Errors of G (snakesense &minus; tracker, in P0)</h2>",
        "<table><thead><tr><th></th><th>MAE</th><th>RMSE</th><th>max</th><th>mean</th><th>range (tracker)</th>"
        f"<th>unit</th></tr></thead><tbody>{rows}</tbody></table>",
        "<h2>Time alignment</h2>",
        f"<p>time offset <b>{result['time_offset_s'] * 1000:+.2f} ms</b> (t_tracker &minus; t_robot at t_ref "
        f"{result['time_alignment']['t_ref_s']:.2f} s); clock drift "
        f"{'not estimated (recording shorter than 120 s, or the offset was given)' if drift is None else f'{drift:+.2f} ppm'}"
        f"; method: {e(result['time_alignment']['method'])}"
        + (f"; correlation peak {result['time_alignment']['correlation_peak']:.3f}"
           if "correlation_peak" in result["time_alignment"] else "") + ".</p>",
        "<h2>Registration</h2>",
        f"<table><thead><tr><th></th><th>xyz (mm)</th><th>roll, pitch, yaw (deg)</th>{std_head}</tr></thead><tbody>"
        + pose_row("tracker_from_base", "tracker_from_base (P0 in the tracker's frame)")
        + pose_row("probe_from_g", "probe_from_g (G in the probe's frame)") + "</tbody></table>",
        f"<p>{'estimated by least squares' if reg['estimated'] else 'given (--registration)'}; residual "
        f"{_f(res['position_rms_mm'])} mm RMS (max {_f(res['position_max_mm'])} mm), "
        f"{_f(res['rotation_rms_deg'])} deg RMS (max {_f(res['rotation_max_deg'])} deg) over {res['rows']} frames"
        + (f"; weakest direction of the fit: {e(' / '.join(cond['weakest_direction']))}, "
           f"{_f(cond['weakest_sensitivity'])} mm RMS per mm or deg" if cond is not None else "")
        + f"; G moved over a spread of {_f(reg['motion']['position_spread_mm'])} mm and turned up to "
          f"{reg['motion']['rotation_from_mean_max_deg']:.1f} deg from its mean orientation.</p>",
        "<table><tbody>",
        f"<tr><th>robot</th><td>{e(result['robot']['file'])}: {result['robot']['modules']} modules, tool "
        f"{e(str(result['robot']['tool']['xyz_mm']))} mm</td></tr>",
        f"<tr><th>snakesense</th><td>{source}, {snake['rows']} rows</td></tr>",
        f"<tr><th>tracker</th><td>{e(tracker['file'])}: {e(tracker['format'])}, {e(tracker['probe'])}, units "
        f"{e(tracker['units'])}, time from {e(tracker['time_source'])}, {tracker['samples']} samples "
        f"({tracker['samples_with_pose']} with a pose, {tracker['lost_samples']} lost)</td></tr>",
        f"<tr><th>command</th><td><code>{e(' '.join(result['command'] or []))}</code></td></tr>",
        f"<tr><th>version</th><td>snakesense {e(result['snakesense_version'])}, schema {e(result['schema'])}</td></tr>",
        "</tbody></table>",
        figures,
        "</body></html>",
    ]
    return "\n".join(p for p in parts if p) + "\n"

