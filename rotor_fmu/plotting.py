"""Plots of simulation results (matplotlib, imported only when a plot is asked for)."""
from __future__ import annotations

import numpy as np

#: the four panels of a tip/hinge overview: (output name, axis label)
TIP_PANELS = (("tip_defl_y", "tip flap deflection [m]"), ("tip_defl_z", "tip lag deflection [m] (lead +)"),
              ("phi", "flap angle phi [rad]"), ("theta", "lag angle theta [rad] (lead +)"))


def plot_tip_panels(time, series, path, title=""):
    """Blade 1's elastic tip deflections and hinge angles against time, saved to ``path``.

    ``series[name]`` is a time series of blade 1 or an array (time, blade).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for a, (name, label) in zip(ax.ravel(), TIP_PANELS):
        y = np.asarray(series[name])
        a.plot(time, y[:, 0] if y.ndim > 1 else y)
        a.set_ylabel(label)
        a.grid(True)
    for a in ax[1]:
        a.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
