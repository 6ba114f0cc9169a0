"""Analysis plots written to PNG files (matplotlib with the Agg backend, no screen needed).

Axes are labelled in the units people read: mm for positions, the SI units otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_pole_map", "plot_levitation_region", "plot_eigenvalues_vs_position"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_pole_map(model, path, *, title: str | None = None, discrete_model=None) -> Path:
    """Pole (x) and zero (o) map of ``model``; with ``discrete_model`` a z-plane panel too."""
    from maglab.linear.analysis import zeros

    plt = _pyplot()
    panels = [model] + ([discrete_model] if discrete_model is not None else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.5), squeeze=False)
    for ax, m in zip(axes[0], panels, strict=True):
        p = m.poles()
        z = zeros(m) if m.n_inputs == m.n_outputs else np.array([])
        ax.axhline(0, color="0.6", lw=0.8)
        ax.axvline(0 if m.dt is None else 1, color="0.6", lw=0.8, ls=":")
        if m.dt is not None:
            t = np.linspace(0, 2 * np.pi, 400)
            ax.plot(np.cos(t), np.sin(t), color="0.5", lw=0.8)
            ax.set_aspect("equal", adjustable="datalim")
        ax.plot(p.real, p.imag, "x", ms=10, mew=2, color="C3", label="poles")
        if z.size:
            ax.plot(z.real, z.imag, "o", mfc="none", ms=9, mew=1.5, color="C0", label="zeros")
        listing = "\n".join(
            f"{lam.real:.5g}" + (f" {lam.imag:+.4g}j" if abs(lam.imag) > 1e-12 else "") for lam in p
        )
        ax.text(0.02, 0.02, "poles:\n" + listing, transform=ax.transAxes, fontsize=8,
                va="bottom", ha="left", bbox={"fc": "white", "ec": "0.7", "alpha": 0.9})
        plane = "s-plane [1/s]" if m.dt is None else f"z-plane (Ts = {m.dt * 1e3:g} ms)"
        ax.set_xlabel("real")
        ax.set_ylabel("imaginary")
        ax.set_title(plane)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path, plt)


def plot_levitation_region(region, path, *, title: str | None = None) -> Path:
    """Holding current versus position with the actuator's current range (seed 001 Fig. 15)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    z_mm = region.positions * 1e3
    i_lo, i_hi = region.current_limits
    ax.plot(z_mm, region.holding_current, color="C0", lw=2, label="holding current")
    ax.axhline(i_hi, color="C3", ls="--", label=f"max current {i_hi:.3g} A")
    if i_lo > 0:
        ax.axhline(i_lo, color="C2", ls=":", label=f"min current {i_lo:.3g} A")
    ax.axvspan(region.z_min * 1e3, region.z_max * 1e3, color="C0", alpha=0.1,
               label="levitation region")
    ax.plot([region.z_max * 1e3], [region.current_at_z_max], "o", color="C3")
    ax.annotate(f"z_max = {region.z_max * 1e3:.2f} mm\nI = {region.current_at_z_max:.2f} A",
                (region.z_max * 1e3, region.current_at_z_max), textcoords="offset points",
                xytext=(-110, 10))
    ax.set_xlabel("position below the coil [mm]")
    ax.set_ylabel("current [A]")
    ax.set_ylim(0, max(i_hi, float(np.nanmax(region.holding_current))) * 1.1)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title or "Levitation region")
    fig.tight_layout()
    return _save(fig, path, plt)


def plot_eigenvalues_vs_position(sweep, path, *, title: str | None = None) -> Path:
    """Open-loop poles and the unstable time constant versus operating point (seed 000
    Figs 5.1-5.3); with a discrete sweep, the z-plane poles as a third panel."""
    plt = _pyplot()
    ncols = 3 if sweep.discrete_poles is not None else 2
    fig, axes = plt.subplots(1, ncols, figsize=(4.8 * ncols, 4))
    z_mm = sweep.positions * 1e3
    axes[0].plot(z_mm, sweep.unstable_time_constant * 1e3, color="C0")
    axes[0].set_xlabel("operating point [mm]")
    axes[0].set_ylabel("time constant 1/s1 [ms]")
    axes[0].set_title("unstable time constant")
    for k in range(sweep.poles.shape[1]):
        axes[1].plot(z_mm, sweep.poles[:, k].real, label=f"s{k + 1}")
    axes[1].set_xlabel("operating point [mm]")
    axes[1].set_ylabel("Re s [1/s]")
    axes[1].set_title("continuous poles")
    axes[1].legend(fontsize=8)
    if sweep.discrete_poles is not None:
        for k in range(sweep.discrete_poles.shape[1]):
            axes[2].plot(z_mm, np.abs(sweep.discrete_poles[:, k]), label=f"z{k + 1}")
        axes[2].axhline(1.0, color="0.5", ls=":")
        axes[2].set_xlabel("operating point [mm]")
        axes[2].set_ylabel("|z|")
        axes[2].set_title(f"discrete poles (Ts = {sweep.Ts * 1e3:g} ms)")
        axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path, plt)


def _save(fig, path, plt) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
