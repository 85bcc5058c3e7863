# SPDX-License-Identifier: Apache-2.0
"""Figures of a replay (matplotlib).

The first three are the figures ``host_sim replay`` draws with gnuplot; the
others are the diagnostics an analyst looks at first. Each takes a
:class:`magcal.Result` and an optional matplotlib ``Axes`` (or ``Figure``)
and returns the Figure; :func:`plot_all` writes them all as PNGs.

- :func:`residuals` - |B| - |H| before (raw) and after calibration over time
- :func:`parameters` - each estimated parameter over time with its 3-sigma band
  (and the truth when the replay had ``truth=``)
- :func:`innovation` - the normalised innovation with the gate
- :func:`coverage` - field direction in the sensor frame (what the data can determine)
- :func:`duty_residual` - final residual against each coil's duty (unmodelled coupling)
- :func:`residual_histogram` - final residual against the noise the filter assumes
"""
from __future__ import annotations

import os
from typing import Any

import numpy as np

__all__ = ["residuals", "parameters", "innovation", "coverage", "duty_residual", "residual_histogram",
           "plot_all"]

_USED = "#1f77b4"
_REJ = "#d62728"
_RAW = "#999999"


def _plt():
    import matplotlib
    if os.environ.get("DISPLAY", "") == "" and matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            matplotlib.use("Agg")
        except Exception:  # noqa: BLE001 - a backend already in use stays
            pass
    import matplotlib.pyplot as plt
    return plt


def _fig(ax: Any, nrows: int = 1, ncols: int = 1, **kw):
    plt = _plt()
    if ax is None:
        fig, axes = plt.subplots(nrows, ncols, **kw)
        return fig, axes
    if hasattr(ax, "add_subplot") and not hasattr(ax, "plot"):
        fig = ax
        axes = fig.subplots(nrows, ncols, **{k: v for k, v in kw.items() if k in ("sharex", "sharey")})
        return fig, axes
    return ax.figure, ax


def _time_axis(result) -> tuple[np.ndarray, str]:
    t = result.residuals["t_s"].to_numpy()
    span = t[-1] - t[0] if t.size else 0
    if span > 3 * 86400:
        return t / 86400.0, "time (days)"
    if span > 3 * 3600:
        return t / 3600.0, "time (h)"
    return t, "time (s)"


def residuals(result, ax: Any = None):
    """|B| - |H| per sample: raw, and with the final estimate (rejected samples in red)."""
    fig, ax = _fig(ax, figsize=(10, 4.5))
    r = result.residuals
    t, tl = _time_axis(result)
    used = r["used"].to_numpy()
    meas = r["measured"].to_numpy()
    ax.plot(t[meas], r["raw_nT"].to_numpy()[meas], ".", ms=3, color=_RAW, label="raw |B| - |H|")
    ax.plot(t[used], r["final_nT"].to_numpy()[used], ".", ms=3, color=_USED, label="calibrated (used)")
    rej = meas & ~used
    if rej.any():
        ax.plot(t[rej], r["final_nT"].to_numpy()[rej], "x", ms=4, color=_REJ, label="calibrated (rejected)")
    rr = result.summary["residual_rms_nT"]
    ax.set_title(f"{_name(result)}: residual RMS {_f(rr['raw'])} nT raw, {_f(rr['final'])} nT calibrated")
    ax.set_xlabel(tl)
    ax.set_ylabel("nT")
    ax.axhline(0, color="k", lw=0.5)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _name(result) -> str:
    return os.path.basename(result.source) or result.source


def _f(v) -> str:
    return "n/a" if v is None else f"{float(v):.1f}"


def parameters(result, fig: Any = None, groups: tuple[str, ...] = ("b", "D", "K")):
    """Each parameter over time with its 3-sigma band (needs ``per_sample=True``),
    the truth as a dashed line when the replay had ``truth=``."""
    plt = _plt()
    if result.estimates is None:
        raise ValueError("parameters(): the result has no per-sample estimates (calibrate(..., per_sample=True))")
    names = [n for n in result.state_names if (n[0] in groups or (n.startswith("b_") and "b" in groups))]
    ncols = 3
    nrows = int(np.ceil(len(names) / ncols))
    if fig is None:
        fig = plt.figure(figsize=(12, 2.2 * nrows + 0.8))
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    e = result.estimates
    t = e["t_s"].to_numpy()
    span = t[-1] - t[0] if t.size else 0
    scale, tl = (3600.0, "time (h)") if span > 3 * 3600 else (1.0, "time (s)")
    truth = result.truth
    for k, name in enumerate(names):
        ax = axes[k // ncols][k % ncols]
        v = e[name].to_numpy()
        s = e[f"sigma_{name}"].to_numpy()
        ax.fill_between(t / scale, v - 3 * s, v + 3 * s, color=_USED, alpha=0.2, lw=0, label="3 sigma")
        ax.plot(t / scale, v, color=_USED, lw=1, label="estimate")
        if truth is not None:
            i = result.state_names.index(name)
            ax.axhline(truth[i], color="k", ls="--", lw=1, label="truth")
        verdict, _ = result.verdict(name)
        unit = " nT" if name[0] in "bK" else ""
        ax.set_title(f"{name}{unit}" + ("" if verdict == "determined" else f" ({verdict})"), fontsize=9,
                     color="k" if verdict == "determined" else _REJ)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        # zoom on the final part: the prior band hides the converged estimate otherwise
        fin = np.isfinite(v) & np.isfinite(s)
        if fin.any():
            tail = slice(len(v) // 5, None)
            lo = np.nanmin((v - 3 * s)[tail]) if np.isfinite(v[tail]).any() else np.nanmin(v - 3 * s)
            hi = np.nanmax((v + 3 * s)[tail]) if np.isfinite(v[tail]).any() else np.nanmax(v + 3 * s)
            if truth is not None:
                tv = truth[result.state_names.index(name)]
                lo, hi = min(lo, tv), max(hi, tv)
            pad = 0.1 * (hi - lo) if hi > lo else 1.0
            ax.set_ylim(lo - pad, hi + pad)
    for k in range(len(names), nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel(tl, fontsize=8)
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{_name(result)}: parameters with 3-sigma bands" + (" and truth" if truth is not None else ""))
    fig.tight_layout()
    return fig


def innovation(result, ax: Any = None):
    """Normalised innovation (innovation / its predicted sigma) with the gate."""
    fig, ax = _fig(ax, figsize=(10, 4))
    r = result.residuals
    t, tl = _time_axis(result)
    ni = r["norm_innovation"].to_numpy()
    used = r["used"].to_numpy()
    ok = np.isfinite(ni)
    ax.plot(t[ok & used], ni[ok & used], ".", ms=3, color=_USED, label="used")
    if (ok & ~used).any():
        ax.plot(t[ok & ~used], ni[ok & ~used], "x", ms=4, color=_REJ, label="rejected")
    g = float(np.sqrt(result.config["gate_nis"]))
    for y in (g, -g):
        ax.axhline(y, color="k", ls="--", lw=0.8)
    ax.text(t[0] if t.size else 0, g, f" gate {g:g} sigma", va="bottom", fontsize=8)
    ax.set_xlabel(tl)
    ax.set_ylabel("innovation / predicted sigma")
    ax.set_title(f"{_name(result)}: normalised innovation")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def coverage(result, fig: Any = None):
    """Field direction in the sensor frame over the samples (Mollweide map of
    azimuth/elevation of the raw field; used in blue, rejected in red), with
    the mean direction and its RMS spread. A small patch means the magnitude
    sees one direction: only the bias and scale along it are observable."""
    plt = _plt()
    if fig is None:
        fig = plt.figure(figsize=(10, 5.5))
    ax = fig.add_subplot(1, 1, 1, projection="mollweide")
    r = result.residuals
    b = r[["bx_nT", "by_nT", "bz_nT"]].to_numpy()
    nb = np.linalg.norm(b, axis=1)
    ok = np.isfinite(nb) & (nb > 0)
    u = np.full_like(b, np.nan)
    u[ok] = b[ok] / nb[ok, None]
    az = np.arctan2(u[:, 1], u[:, 0])
    el = np.arcsin(np.clip(u[:, 2], -1, 1))
    used = r["used"].to_numpy()
    ax.plot(az[ok & used], el[ok & used], ".", ms=3, color=_USED, label="used")
    if (ok & ~used).any():
        ax.plot(az[ok & ~used], el[ok & ~used], "x", ms=3, color=_REJ, label="not used")
    af = result.summary["along_field"]
    d = af["direction"]
    if d and all(x is not None for x in d):
        ax.plot(np.arctan2(d[1], d[0]), np.arcsin(np.clip(d[2], -1, 1)), "k*", ms=12, label="mean direction")
    ax.grid(True, alpha=0.4)
    ax.set_xlabel("azimuth atan2(y, x) in the sensor frame")
    ax.set_ylabel("elevation asin(z)")
    ax.set_title(f"{_name(result)}: field direction in the sensor frame (spread {_f(af['spread_deg'])} deg RMS)",
                 pad=20)
    ax.legend(loc="lower right", fontsize=8)
    return fig


def duty_residual(result, fig: Any = None, duty: Any = None, label: str = "duty"):
    """Final residual against each coil's duty (used samples). A slope left
    after calibration is coupling the model does not remove (model 9 on a
    log with torquing, a wrong --lag or --duty-scale).

    ``duty`` (n x 3, one row per sample of ``result.residuals``) plots against
    other columns than the replay's duties, e.g. the raw PWM of a log whose
    full scale is unknown (``label`` names them on the axes)."""
    plt = _plt()
    if fig is None:
        fig = plt.figure(figsize=(12, 4))
    axes = fig.subplots(1, 3, sharey=True)
    r = result.residuals
    used = r["used"].to_numpy()
    res = r["final_nT"].to_numpy()
    lag = result.lag
    if duty is not None:
        u_all = np.asarray(duty.to_numpy() if hasattr(duty, "to_numpy") else duty, dtype=float)
        if u_all.shape != (len(r), 3):
            raise ValueError(f"duty: shape {u_all.shape}; expected ({len(r)}, 3), one row per sample of the result")
    elif result.have_duty:
        u_all = r[["ux", "uy", "uz"]].to_numpy()
    else:
        u_all = None
    for i, ax in enumerate(axes):
        ax.set_xlabel(f"{label} {'xyz'[i]}" + (" (previous row, lag 1)" if lag == 1 and duty is None else ""))
        ax.grid(alpha=0.3)
        if u_all is None:
            ax.text(0.5, 0.5, "no duty columns in the log", transform=ax.transAxes, ha="center")
            continue
        u = u_all[:, i]
        if lag == 1 and duty is None:
            u = np.concatenate([[np.nan], u[:-1]])
        ok = used & np.isfinite(u) & np.isfinite(res)
        ax.plot(u[ok], res[ok], ".", ms=3, color=_USED, alpha=0.6)
        if ok.sum() > 2 and np.ptp(u[ok]) > 0:
            p = np.polyfit(u[ok], res[ok], 1)
            xs = np.linspace(u[ok].min(), u[ok].max(), 2)
            ax.plot(xs, np.polyval(p, xs), "k-", lw=1, label=f"slope {p[0]:.3g} nT per {label} unit")
            ax.legend(fontsize=8)
    axes[0].set_ylabel("calibrated |B| - |H| (nT)")
    fig.suptitle(f"{_name(result)}: residual against each coil's {label} (model {result.model})")
    fig.tight_layout()
    return fig


def predicted_sigma(result) -> np.ndarray:
    """Per-sample sigma of the magnitude residual the filter's noise model
    predicts: sqrt(sensor_noise^2 + ref_sigma_k^2), ref_sigma_k the row's
    href_sigma_nT or the configured ref_sigma_nT (+ ref_sigma_rel * |H|),
    the noise along the field being that of one axis for equal axes."""
    c = result.config
    r = result.residuals
    b = r[["bx_nT", "by_nT", "bz_nT"]].to_numpy()
    nb = np.linalg.norm(b, axis=1)
    u = b / np.where(nb > 0, nb, 1.0)[:, None]
    noise = np.asarray(c["sensor_noise_nT"], float)
    s_sensor2 = (u ** 2) @ (noise ** 2)
    hs = r["href_sigma_nT"].to_numpy()
    ref = np.where(hs > 0, hs, c["ref_sigma_nT"])
    ref2 = ref ** 2 + (c["ref_sigma_rel"] * r["href_nT"].to_numpy()) ** 2
    return np.sqrt(s_sensor2 + ref2)


def residual_histogram(result, ax: Any = None, bins: int = 60):
    """Histogram of the final residual of the used samples against the density
    the noise model predicts (a mixture of the per-sample Gaussians)."""
    fig, ax = _fig(ax, figsize=(8, 4.5))
    r = result.residuals
    used = r["used"].to_numpy()
    res = r["final_nT"].to_numpy()
    ok = used & np.isfinite(res)
    x = res[ok]
    s = predicted_sigma(result)[ok]
    if x.size == 0:
        ax.text(0.5, 0.5, "no used sample", transform=ax.transAxes, ha="center")
        return fig
    lim = max(4 * float(np.median(s)), float(np.percentile(np.abs(x), 99.5)))
    ax.hist(x, bins=bins, range=(-lim, lim), density=True, color=_USED, alpha=0.6,
            label=f"calibrated residual, RMS {np.sqrt(np.mean(x ** 2)):.1f} nT")
    xs = np.linspace(-lim, lim, 400)
    ss = np.sort(s)[:: max(1, len(s) // 400)]
    dens = np.mean(np.exp(-0.5 * (xs[:, None] / ss[None, :]) ** 2) / (np.sqrt(2 * np.pi) * ss[None, :]), axis=1)
    ax.plot(xs, dens, "k-", lw=1.5, label=f"predicted noise (median sigma {np.median(s):.1f} nT)")
    ax.set_xlabel("calibrated |B| - |H| (nT)")
    ax.set_ylabel("density")
    ax.set_title(f"{_name(result)}: residual against the noise the filter assumes")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def plot_all(result, out_dir: str | os.PathLike, prefix: str = "", duty: Any = None,
             duty_label: str = "duty") -> list[str]:
    """Write every figure as a PNG into out_dir; returns the paths
    (``duty``, ``duty_label``: see :func:`duty_residual`)."""
    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    figs = {"residual": residuals(result), "innovation": innovation(result), "coverage": coverage(result),
            "duty_residual": duty_residual(result, duty=duty, label=duty_label),
            "residual_histogram": residual_histogram(result)}
    if result.estimates is not None:
        figs["parameters"] = parameters(result)
    paths = []
    for name, fig in figs.items():
        p = os.path.join(os.fspath(out_dir), f"{prefix}{name}.png")
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths
