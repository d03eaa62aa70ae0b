"""Figures: the paper's Fig. 1 (mean velocity over trials vs steps) and sweep heatmaps.

Fig. 1 curve: for each trial, the trailing moving average of its per-step
reward over `smooth` steps (cm/step); the line is the mean over trials, the
dark band +-1 standard deviation over trials, the light band the 95 %
confidence interval of the mean (Student t). Figures are drawn on matplotlib's
Agg canvas without pyplot, so no display is needed.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from rlsnac.core.atomic_files import write_bytes_atomic
from rlsnac.learners.registry import LEARNERS

# Two-sided 95 % Student-t quantiles by degrees of freedom (scipy is not a
# dependency); past 30 the normal 1.96 is within 4 %.
_T95 = {
    1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
    9: 2.262, 10: 2.228, 12: 2.179, 15: 2.131, 20: 2.086, 25: 2.060, 30: 2.042,
}  # fmt: skip

STYLES = {"nac": "-", "sga": "--"}  # the paper: solid RLS-NAC, dashed SGA


def t95(dof: int) -> float:
    if dof < 1:
        return float("nan")
    keys = [k for k in _T95 if k <= dof]
    return _T95[max(keys)] if dof <= 30 else 1.96


def trailing_mean(rewards: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average along the last axis; the first window-1 entries average
    what is there so far. NaN (a stopped trial) propagates from its step on."""
    if window < 1:
        raise ValueError(f"window={window} is not a positive integer")
    c = np.cumsum(rewards, axis=-1)
    out = np.empty_like(c)
    w = min(window, rewards.shape[-1])
    out[..., :w] = c[..., :w] / np.arange(1, w + 1)
    out[..., w:] = (c[..., w:] - c[..., :-w]) / w
    return out


def curve_stats(rewards: np.ndarray, window: int) -> dict[str, np.ndarray]:
    """Mean, std and 95 % CI half-width over trials of the smoothed curves, (steps,) each."""
    sm = trailing_mean(rewards, window)
    n = np.isfinite(sm).sum(axis=0)
    mean = np.nanmean(sm, axis=0) if sm.shape[0] else sm
    std = np.nanstd(sm, axis=0, ddof=1) if sm.shape[0] > 1 else np.zeros_like(mean)
    counts, where = np.unique(n, return_inverse=True)  # one t quantile per trial count
    quantile = np.array([t95(int(k) - 1) for k in counts])[where.reshape(n.shape)]
    half = quantile * std / np.sqrt(np.maximum(n, 1))
    return {"mean": mean, "std": std, "ci95": half, "n": n}


def plot_fig1(
    curves: dict[str, np.ndarray],
    path: str | Path,
    *,
    smooth: int,
    title: str,
    limit: float | None = None,
    limit_label: str = "best achievable",
    every: int = 10,
) -> None:
    """Draws Fig. 1 from per-learner rewards (trials, steps) and writes a PNG atomically."""
    fig, ax = new_figure(figsize=(7.0, 4.2), dpi=120)
    for algo, rewards in curves.items():
        st = curve_stats(rewards, smooth)
        steps = np.arange(1, rewards.shape[1] + 1)[::every]
        m, s, h = st["mean"][::every], st["std"][::every], st["ci95"][::every]
        name = LEARNERS[algo].label if algo in LEARNERS else algo
        label = f"{name} (mean of {rewards.shape[0]} trials)"
        (line,) = ax.plot(steps, m, STYLES.get(algo, "-"), lw=1.6, label=label)
        ax.fill_between(steps, m - s, m + s, color=line.get_color(), alpha=0.15, lw=0)
        ax.fill_between(steps, m - h, m + h, color=line.get_color(), alpha=0.35, lw=0)
    if limit is not None:
        ax.axhline(limit, color="k", lw=1.0, ls=":", label=f"{limit_label} ({limit:.2f})")
    ax.set_xlabel("control step")
    ax.set_ylabel(f"velocity, cm/step (trailing mean over {smooth} steps)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.set_xlim(0, max(r.shape[1] for r in curves.values()))
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(
        handles,
        labels,
        loc="lower right",
        fontsize=8,
        title="light band: ±1 std over trials\ndark band: 95 % CI of the mean",
        title_fontsize=8,
    )
    fig.tight_layout()
    _save(fig, path)


def _mean_band(ax, sm: np.ndarray, every: int, label: str, lw: float) -> int:
    """The mean over trials of smoothed curves sm (trials, m), sampled every `every` steps,
    and its ±1 std band; returns the last step drawn."""
    steps = every * np.arange(1, sm.shape[1] + 1)
    m = np.nanmean(sm, axis=0)
    s = np.nanstd(sm, axis=0, ddof=1) if sm.shape[0] > 1 else np.zeros_like(m)
    (line,) = ax.plot(steps, m, lw=lw, label=label)
    ax.fill_between(steps, m - s, m + s, color=line.get_color(), alpha=0.15, lw=0)
    return int(steps[-1])


def plot_smoothed(
    curves: dict[str, np.ndarray],
    every: int,
    path: str | Path,
    *,
    title: str,
    ylabel: str,
    limit: float | None = None,
    limit_label: str = "best achievable",
) -> None:
    """Already-smoothed curves (trials, m) sampled at steps every, 2 every, ...: the mean
    over trials and a ±1 std band, on a log-scaled step axis; writes a PNG atomically."""
    fig, ax = new_figure(figsize=(7.5, 4.6), dpi=120)
    end = max([_mean_band(ax, sm, every, label, lw=1.5) for label, sm in curves.items()] + [1])
    if limit is not None:
        ax.axhline(limit, color="k", lw=1.0, ls=":", label=f"{limit_label} ({limit:.2f})")
    ax.set_xscale("log")
    ax.set_xlim(every * 5, end)
    ax.set_xlabel("control step (log scale)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper left", fontsize=7, title="band: ±1 std over trials", title_fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def plot_heatmap(
    values: np.ndarray,
    xs: list,
    ys: list,
    path: str | Path,
    *,
    xlabel: str,
    ylabel: str,
    title: str,
    annotations: list[list[str]] | None = None,
) -> None:
    """A grid of final velocities, values[i, j] for ys[i], xs[j], annotated in each cell."""
    fig, ax = new_figure(figsize=(1.6 + 1.3 * len(xs), 1.2 + 0.55 * len(ys)), dpi=120)
    im = ax.imshow(values, cmap="viridis", aspect="auto", origin="lower")
    ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
    ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    lo, hi = np.nanmin(values), np.nanmax(values)
    for i in range(len(ys)):
        for j in range(len(xs)):
            text = annotations[i][j] if annotations else f"{values[i, j]:.2f}"
            # Dark text on the bright end of viridis, light text on the dark end.
            bright = hi > lo and (values[i, j] - lo) / (hi - lo) > 0.6
            ax.text(j, i, text, ha="center", va="center", fontsize=7, color="k" if bright else "w")
    fig.colorbar(im, ax=ax, label="final velocity, cm/step")
    fig.tight_layout()
    _save(fig, path)


def plot_panels(
    panels: list[dict],
    path: str | Path,
    *,
    ylabel: str,
    suptitle: str,
) -> None:
    """Side-by-side panels of already-smoothed curves on a linear step axis (the paper's
    Fig. 1 look): each panel {"title", "curves" {label: (trials, m)}, "every", "limit"};
    the mean over trials and a ±1 std band; writes a PNG atomically."""
    fig, axes = new_figure((5.2 * len(panels), 4.4), 120, panels=len(panels))
    for ax, panel in zip(axes, panels, strict=True):
        every = panel["every"]
        end = max([_mean_band(ax, sm, every, label, lw=1.4)
                   for label, sm in panel["curves"].items()] + [1])  # fmt: skip
        if panel.get("limit") is not None:
            lim = panel["limit"]
            ax.axhline(lim, color="k", lw=1.0, ls=":", label=f"best achievable ({lim:.3f})")
        ax.set_xlim(0, end)
        ax.set_xlabel("control step")
        ax.set_ylabel(ylabel)
        ax.set_title(panel["title"], fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=7, title="band: ±1 std over trials",
                  title_fontsize=7)  # fmt: skip
    fig.suptitle(suptitle, fontsize=11)
    fig.tight_layout()
    _save(fig, path)


def new_figure(figsize: tuple[float, float], dpi: int, panels: int | None = None):
    """A figure and its axes on the Agg canvas, without pyplot: no global figure
    registry to close, no backend selection, and less import time. With `panels`,
    the axes are that many side by side (an array)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    if panels is None:
        return fig, fig.add_subplot()
    return fig, fig.subplots(1, panels, squeeze=False)[0]


def _save(fig, path: str | Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png")
    write_bytes_atomic(path, buf.getvalue())
