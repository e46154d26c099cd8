"""PNG plots of a recorded run and of the analyses (matplotlib, Agg backend, no display).

`plot_run(bag_dir, out_dir)` reads only the bag (the same source the checker uses), so a plot made
today and one made from an archived bag next year show the same thing. Speeds are in km/h
(what railway people read), everything else SI; creepage on a log axis because an
uncontrolled slip runs to several hundred per cent while lambda* is about 1 %.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

KMH = 3.6
DPI = 110
COLOURS = {
    "vehicle": "black",
    "left": "tab:blue",
    "right": "tab:red",
    "measured": "tab:orange",
    "demand": "tab:gray",
    "command": "tab:green",
    "estimate": "tab:purple",
    "threshold": "tab:red",
    "slip": "gold",
    "reducing": "tab:cyan",
}
RUN_TOPICS = {
    "/plant/wheelset_state": (
        "omega_left",
        "omega_right",
        "rolling_radius_left",
        "rolling_radius_right",
        "vehicle_speed",
        "creepage_left",
        "creepage_right",
        "creepage_at_peak_left",
        "creepage_at_peak_right",
        "shaft_torque",
    ),
    "/encoder/wheel_speed": ("omega", "valid"),
    "/estimator/torsion": ("torsional_torque",),
    "/detector/vibration": ("magnitude", "threshold", "slip"),
    "/controller/torque_command": ("driver_demand", "command", "reduction"),
}
"""Topic -> fields the run plot reads; missing topics leave their traces out."""
CREEPAGE_FLOOR = 1e-4
"""Lower limit of the log creepage axis (creepage below it is clipped, not hidden)."""
CLOSEUP_BEFORE_S = 0.1
CLOSEUP_AFTER_S = 0.6
"""The close shot spans [t_event - 0.1 s, t_event + 0.6 s]: long enough for the thesis's
detection window (under 0.5 s) and a few tens of 60 Hz cycles."""


def _aligned(run: Any) -> dict[str, np.ndarray]:
    """Fields of RUN_TOPICS on the wheelset-state stamps (first message of each stamp)."""
    base = run.topics["/plant/wheelset_state"]
    _, first = np.unique(base.stamp_ns, return_index=True)
    stamps = base.stamp_ns[first]
    out: dict[str, np.ndarray] = {"t": stamps / 1e9}
    for topic, names in RUN_TOPICS.items():
        if topic not in run.topics or len(run.topics[topic]) == 0:
            continue
        data = run.topics[topic]
        uniq, idx = np.unique(data.stamp_ns, return_index=True)
        pos = np.clip(np.searchsorted(uniq, stamps), 0, uniq.size - 1)
        hit = uniq[pos] == stamps
        for name in names:
            if name not in data.fields:
                continue
            values = np.asarray(data.fields[name], dtype=float)[idx][pos]
            values = np.where(hit, values, np.nan)
            key = "omega_measured" if topic == "/encoder/wheel_speed" and name == "omega" else name
            key = "speed_valid" if topic == "/encoder/wheel_speed" and name == "valid" else key
            out[key] = values
    from readhesion_analysis.check import controller_reducing

    reducing = controller_reducing(run)
    if reducing is not None:
        command_stamps, state = reducing
        pos = np.clip(np.searchsorted(command_stamps, stamps), 0, command_stamps.size - 1)
        out["reducing"] = np.where(command_stamps[pos] == stamps, state[pos], False).astype(float)
    return out


def _intervals(t: np.ndarray, flag: np.ndarray) -> list[tuple[float, float]]:
    """[start, end) times of the runs where ``flag`` is true."""
    f = np.asarray(flag, dtype=bool)
    if f.size == 0:
        return []
    edges = np.diff(np.concatenate(([0], f.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-3
    return [(float(t[s]), float(t[e - 1]) + dt) for s, e in zip(starts, ends, strict=True)]


def _shade_slip(
    ax: Axes,
    t: np.ndarray,
    slip: np.ndarray | None,
    label: bool,
    colour: str = COLOURS["slip"],
    text: str = "slip flag",
) -> None:
    if slip is None:
        return
    for i, (a, b) in enumerate(_intervals(t, np.nan_to_num(slip) > 0.5)):
        ax.axvspan(a, b, color=colour, alpha=0.35, lw=0, label=text if label and i == 0 else None)


def _event_line(ax: Axes, t_event: float | None, label: bool = False) -> None:
    if t_event is not None:
        ax.axvline(t_event, color="k", ls=":", lw=1.0, label="t_event" if label else None)


def _fmt(value: Any, unit: str = "", digits: int = 3) -> str:
    if value is None:
        return "never" if unit == "s" else "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}{(' ' + unit) if unit else ''}"
    return f"{value}{(' ' + unit) if unit else ''}"


def kpi_line(figures: Mapping[str, Any] | None) -> str:
    """One line of the headline KPIs for a title."""
    if not figures:
        return "KPIs unavailable"
    peak = figures.get("peak_creepage")
    peak_s = f"{100 * peak:.3g} %" if isinstance(peak, (int, float)) else "-"
    return (
        f"peak creepage {peak_s}, detection {_fmt(figures.get('detection_latency_s'), 's')}, "
        f"recovery {_fmt(figures.get('recovery_time_s'), 's')}, "
        f"peak shaft torque {_fmt(figures.get('peak_torsional_torque_Nm'), 'N m', 4)}, "
        f"false alarms {figures.get('false_alarms', '-')}"
    )


def plot_series(
    s: Mapping[str, np.ndarray],
    title: str,
    out_path: Path,
    t_event: float | None = None,
    figures: Mapping[str, Any] | None = None,
) -> Path:
    """The six-panel run figure from aligned series (names as the message fields).

    Panels: speeds [km/h]; creepage of both wheels with lambda*; shaft torque overview; a
    close shot around t_event; vibration magnitude against the threshold with the slip flag
    shaded; driver demand and command.
    """
    t = np.asarray(s["t"], dtype=float)
    slip = s.get("slip")
    fig, axes = plt.subplots(3, 2, figsize=(15, 11), constrained_layout=True)
    fig.suptitle(f"{title}\n{kpi_line(figures)}", fontsize=12)
    ax_v, ax_lam, ax_ts, ax_close, ax_mag, ax_cmd = axes.ravel()

    r_l = s.get("rolling_radius_left", np.full_like(t, 0.5))
    r_r = s.get("rolling_radius_right", np.full_like(t, 0.5))
    ax_v.plot(t, s["vehicle_speed"] * KMH, color=COLOURS["vehicle"], lw=1.6, label="vehicle")
    ax_v.plot(
        t,
        s["omega_left"] * r_l * KMH,
        color=COLOURS["left"],
        lw=1.0,
        label="left wheel (free) surface",
    )
    ax_v.plot(
        t,
        s["omega_right"] * r_r * KMH,
        color=COLOURS["right"],
        lw=1.0,
        label="right wheel (motor side) surface",
    )
    if "omega_measured" in s:
        meas = np.where(
            np.nan_to_num(s.get("speed_valid", np.ones_like(t))) > 0.5,
            s["omega_measured"] * r_r * KMH,
            np.nan,
        )
        ax_v.plot(
            t, meas, color=COLOURS["measured"], lw=0.7, alpha=0.8, label="right wheel as measured"
        )
    ax_v.set_ylabel("speed [km/h]")
    ax_v.set_title("Wheel surface and vehicle speeds")

    for side in ("left", "right"):
        lam = np.clip(
            np.nan_to_num(s[f"creepage_{side}"], nan=CREEPAGE_FLOOR), CREEPAGE_FLOOR, None
        )
        ax_lam.plot(t, lam, color=COLOURS[side], lw=1.0, label=f"creepage {side}")
        dash = (0, (5, 5)) if side == "left" else (5, (5, 5))
        ax_lam.plot(
            t,
            s[f"creepage_at_peak_{side}"],
            color=COLOURS[side],
            ls=dash,
            lw=1.2,
            label=f"lambda* {side}",
        )
    ax_lam.set_yscale("log")
    ax_lam.set_ylim(bottom=CREEPAGE_FLOOR)
    ax_lam.set_ylabel("creepage [1] (log)")
    ax_lam.set_title("Creepage of both wheels; dashed: creepage at the curve's peak (lambda*)")

    ax_ts.plot(t, s["shaft_torque"] / 1e3, color="tab:brown", lw=0.6, label="shaft torque (true)")
    ax_ts.set_ylabel("shaft torque [kN m]")
    ax_ts.set_title("Axle torsional torque")

    detect_at = None
    if figures is not None and figures.get("detection_latency_s") is not None and t_event:
        detect_at = t_event + float(figures["detection_latency_s"])
    close_title = "Close shot around the event"
    if t_event is not None and detect_at is not None and detect_at > t_event + CLOSEUP_AFTER_S:
        lo, hi = detect_at - CLOSEUP_AFTER_S, detect_at + CLOSEUP_BEFORE_S
        close_title = "Close shot before the (late) detection"
    elif t_event is not None:
        lo, hi = t_event - CLOSEUP_BEFORE_S, t_event + CLOSEUP_AFTER_S
    else:
        lo, hi = t[0], min(t[-1], t[0] + CLOSEUP_BEFORE_S + CLOSEUP_AFTER_S)
    w = (t >= lo) & (t <= hi)
    ax_close.plot(
        t[w], s["shaft_torque"][w] / 1e3, color="tab:brown", lw=0.9, label="shaft torque (true)"
    )
    ax_close.set_ylabel("shaft torque [kN m]", color="tab:brown")
    ax_close.set_xlim(lo, hi)
    if "torsional_torque" in s:
        twin = ax_close.twinx()
        twin.plot(
            t[w],
            s["torsional_torque"][w],
            color=COLOURS["estimate"],
            lw=0.8,
            label="Kalman estimate of the variation",
        )
        twin.set_ylabel("estimated torsional variation [N m]", color=COLOURS["estimate"])
        twin.legend(loc="lower right", fontsize=8)
    if detect_at is not None:
        ax_close.axvline(detect_at, color=COLOURS["threshold"], lw=1.2, label="slip detected")
    _shade_slip(ax_close, t, slip, label=False)
    ax_close.set_title(f"{close_title} ({hi - lo:.2g} s)")

    if "magnitude" in s:
        ax_mag.plot(
            t, s["magnitude"], color=COLOURS["estimate"], lw=1.0, label="vibration magnitude at f_n"
        )
        ax_mag.plot(
            t, s["threshold"], color=COLOURS["threshold"], ls="--", lw=1.0, label="threshold"
        )
        top = float(np.nanmax(s["magnitude"])) if np.isfinite(s["magnitude"]).any() else 1.0
        thr = float(np.nanmax(s["threshold"])) if np.isfinite(s["threshold"]).any() else 1.0
        ax_mag.set_ylim(0, 1.15 * max(top, thr, 1e-9))
    _shade_slip(ax_mag, t, slip, label=True)
    ax_mag.set_ylabel("magnitude [N m]")
    ax_mag.set_title("Vibration detector: magnitude against threshold, slip flag shaded")

    if "driver_demand" in s:
        ax_cmd.plot(t, s["driver_demand"], color=COLOURS["demand"], lw=2.0, label="driver demand")
        ax_cmd.plot(t, s["command"], color=COLOURS["command"], lw=1.0, label="command to drive")
    if "reducing" in s:
        _shade_slip(ax_cmd, t, s["reducing"], True, COLOURS["reducing"], "controller reducing")
    else:
        _shade_slip(ax_cmd, t, slip, label=True)
    ax_cmd.set_ylabel("motor torque [N m]")
    ax_cmd.set_title("Driver demand and re-adhesion controller command")

    for i, ax in enumerate(axes.ravel()):
        _event_line(ax, t_event, label=(i in (0, 3)))
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("time [s]")
        if i != 3:
            ax.set_xlim(t[0], t[-1])
        ax.legend(loc="best", fontsize=8)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=DPI)
    plt.close(fig)
    return out_path


def _description(bag_dir: Path, out_dir: Path) -> str:
    for candidate in (out_dir / "summary.json", bag_dir.parent / "summary.json"):
        try:
            return str(json.loads(candidate.read_text(encoding="utf-8")).get("description", ""))
        except (OSError, ValueError):
            continue
    return ""


def plot_run(bag_dir: Path | str, out_dir: Path | str) -> list[Path]:
    """Plot a recorded run into ``out_dir``; returns the PNG paths (`readhesion run` calls it)."""
    from readhesion_analysis.check import kpi_figures
    from readhesion_analysis.reader import read_bag

    bag_dir, out_dir = Path(bag_dir), Path(out_dir)
    run = read_bag(bag_dir)
    run.require(["/plant/wheelset_state"])
    series = _aligned(run)
    figures = kpi_figures(run)
    t_event = figures.get("t_event_s") if figures else None
    if t_event is None and "t_event_s" in run.custom_data:
        t_event = float(run.custom_data["t_event_s"])
    scenario = run.custom_data.get("scenario", bag_dir.name)
    controller = run.custom_data.get("controller", "?")
    desc = _description(bag_dir, out_dir)
    title = f"{scenario} / controller: {controller}" + (f"  ({desc})" if desc else "")
    return [plot_series(series, title, out_dir / "run_overview.png", t_event, figures)]


# ---- analysis plots ------------------------------------------------------------------------


def plot_eigen_migration(cases: Sequence[Mapping[str, Any]], out_path: Path, title: str) -> Path:
    """Eigenvalue migration along creep curves (Figs 4.23-4.26): one panel per case with
    ``eigenvalues`` (n x 3 complex), ``creepages`` (n), ``creepage_at_peak`` and ``label``;
    '*' where the operating point is on the rising (stable) branch, 'o' beyond the peak."""
    n = len(cases)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(7 * cols, 5.2 * rows), squeeze=False, constrained_layout=True
    )
    fig.suptitle(title, fontsize=12)
    for ax, case in zip(axes.ravel(), cases, strict=False):
        eig = np.asarray(case["eigenvalues"])
        lam = np.asarray(case["creepages"])
        stable = lam <= case["creepage_at_peak"]
        for sel, marker, text in (
            (stable, "*", "rising branch (lambda <= lambda*)"),
            (~stable, "o", "falling branch (lambda > lambda*)"),
        ):
            e = eig[sel].ravel()
            c = np.repeat(lam[sel], 3)
            sc = ax.scatter(
                e.real,
                e.imag,
                c=c,
                cmap="viridis",
                marker=marker,
                s=22,
                norm=matplotlib.colors.LogNorm(vmin=lam.min(), vmax=lam.max()),
                facecolors=None,
                label=text,
            )
        fig.colorbar(sc, ax=ax, label="creepage of the operating point")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xscale("symlog", linthresh=10.0)
        ax.set_xlabel("real part [1/s] (symlog)")
        ax.set_ylabel("imaginary part [rad/s]")
        ax.set_title(case["label"], fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=DPI)
    plt.close(fig)
    return out_path


def plot_bode(
    f_hz: np.ndarray,
    responses: Sequence[tuple[str, np.ndarray, float, tuple[float, float]]],
    out_path: Path,
    title: str,
) -> Path:
    """Bode diagram of band-pass filters (Fig 5.4): (label, complex response, f0, -3 dB
    points) per filter, the -3 dB points marked; a third panel zooms on f - f0 in +-6 Hz.
    Labels starting with 'analog' are drawn dashed black."""
    fig = plt.figure(figsize=(11, 11), constrained_layout=True)
    grid = fig.add_gridspec(3, 1, height_ratios=(1.2, 0.9, 1.0))
    ax_m = fig.add_subplot(grid[0])
    ax_p = fig.add_subplot(grid[1], sharex=ax_m)
    ax_z = fig.add_subplot(grid[2])
    fig.suptitle(title, fontsize=12)
    for label, h, f0, (lo, hi) in responses:
        analog = label.startswith("analog")
        style = {"color": "k", "ls": "--", "lw": 1.0} if analog else {"lw": 1.4}
        mag = 20 * np.log10(np.maximum(np.abs(h), 1e-12))
        (line,) = ax_m.semilogx(
            f_hz, mag, label=f"{label}: -3 dB at {lo:.3f} / {hi:.3f} Hz", **style
        )
        colour = line.get_color()
        ax_m.plot([lo, hi], [-3.0103, -3.0103], "o", color=colour, ms=4)
        ax_p.semilogx(f_hz, np.degrees(np.angle(h)), label=label, **style)
        near = np.abs(f_hz - f0) <= 6.0
        ax_z.plot(f_hz[near] - f0, mag[near], label=f"{label} (f0 = {f0:g} Hz)", **style)
        ax_z.plot([lo - f0, hi - f0], [-3.0103, -3.0103], "o", color=colour, ms=4)
    for ax in (ax_m, ax_z):
        ax.axhline(-3.0103, color="k", ls=":", lw=0.8)
        ax.set_ylabel("magnitude [dB]")
    ax_m.set_ylim(-60, 5)
    ax_z.set_ylim(-16, 1)
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_z.set_xlabel("f - f0 [Hz]")
    ax_z.set_title("Zoom on the pass band: -3 dB points at about f0 -+ 1.5 Hz", fontsize=10)
    for ax in (ax_m, ax_p, ax_z):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=DPI)
    plt.close(fig)
    return out_path


def plot_encoder_ramp(
    t: np.ndarray,
    omega_true: np.ndarray,
    methods: Sequence[tuple[str, np.ndarray, np.ndarray]],
    out_path: Path,
    title: str,
) -> Path:
    """Speed calculation methods on the ramp test signal (Figs 5.38, 5.40, 5.41): one panel per
    (label, omega, valid) with the true speed, and the error of each beneath."""
    n = len(methods)
    fig, axes = plt.subplots(n, 2, figsize=(14, 3.2 * n), squeeze=False, constrained_layout=True)
    fig.suptitle(title, fontsize=12)
    for row, (label, omega, valid) in enumerate(methods):
        ax, ax_e = axes[row]
        shown = np.where(valid, omega, np.nan)
        ax.plot(t, omega_true, color="k", lw=1.5, label="test signal")
        ax.plot(t, shown, color="tab:orange", lw=0.8, label=label)
        ax.set_ylabel("axle speed [rad/s]")
        ax.set_title(label, fontsize=10)
        err = shown - omega_true
        ok = np.isfinite(err) & (omega_true > 10.0)
        rms = float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any() else float("nan")
        ax_e.plot(t, err, color="tab:red", lw=0.7)
        ax_e.set_ylabel("error [rad/s]")
        ax_e.set_title(f"error; RMS above 10 rad/s = {rms:.3g} rad/s", fontsize=10)
        for a in (ax, ax_e):
            a.grid(True, alpha=0.3)
            a.set_xlabel("time [s]")
        ax.legend(fontsize=8, loc="upper left")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=DPI)
    plt.close(fig)
    return out_path


def plot_heatmaps(
    panels: Sequence[tuple[str, np.ndarray, Sequence[Sequence[str]], bool]],
    row_labels: Sequence[str],
    col_labels: Sequence[str],
    out_path: Path,
    title: str,
    xlabel: str = "initial speed [km/h]",
    ncols: int = 1,
    ylabel: str = "",
) -> Path:
    """Heat maps (rows x columns), one per (title, values, cell texts, log colour scale), laid
    out ``ncols`` to a row; NaN cells are grey and show their text (e.g. 'missed', 'no slip')."""
    n = len(panels)
    nrows = -(-n // ncols)
    width = max(9.0, 3.5 + 1.05 * len(col_labels)) if ncols == 1 else 2.5 + 0.75 * len(col_labels)
    fig, axes = plt.subplots(
        nrows,
        ncols,
        figsize=(width * ncols, nrows * (1.3 + 0.42 * len(row_labels)) + 0.6),
        squeeze=False,
        constrained_layout=True,
    )
    fig.suptitle(title, fontsize=11)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    for ax, (label, values, texts, log) in zip(list(axes.flat)[:n], panels, strict=True):
        v = np.asarray(values, dtype=float)
        cmap = matplotlib.colormaps["magma_r"].copy()
        cmap.set_bad("lightgrey")
        finite = v[np.isfinite(v) & ((v > 0) if log else np.isfinite(v))]
        vmax = float(finite.max()) if finite.size else 1.0
        vmin = float(finite.min()) if (finite.size and log) else 0.0
        if log:
            vmin = max(vmin, 1e-3 * vmax)  # three decades: outliers saturate, not flatten
        norm: Any = (
            matplotlib.colors.LogNorm(vmin=max(vmin, 1e-6), vmax=max(vmax, 2 * max(vmin, 1e-6)))
            if log
            else matplotlib.colors.Normalize(vmin=0.0, vmax=max(vmax, 1e-9))
        )
        masked = np.ma.masked_where(~np.isfinite(v) | ((v <= 0) if log else False), v)
        im = ax.imshow(masked, cmap=cmap, aspect="auto", norm=norm)
        for i in range(v.shape[0]):
            for j in range(v.shape[1]):
                x = v[i, j]
                dark = bool(np.isfinite(x) and norm(x) > 0.6)
                ax.text(
                    j,
                    i,
                    texts[i][j],
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="white" if dark else "black",
                )
        ax.set_xticks(range(len(col_labels)), col_labels)
        ax.set_yticks(range(len(row_labels)), row_labels)
        ax.set_xlabel(xlabel)
        if ylabel:
            ax.set_ylabel(ylabel)
        ax.set_title(label, fontsize=10)
        fig.colorbar(im, ax=ax, shrink=0.8)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=DPI)
    plt.close(fig)
    return out_path
