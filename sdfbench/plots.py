"""matplotlib without a display, one way for every plot: `pyplot()` gives pyplot on the Agg
backend with plain-text titles (no mathtext, no TeX: docs/design.md, Files, places and user
text), `log_axes` the look of the log-log plots, `png(fig)` the figure as PNG bytes (and closes
it)."""

from __future__ import annotations

import io


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    # user text (scene names) is plain text in every title and label: a `$` is a dollar, never
    # mathtext (a name with one ended `report` and `bench` in a ValueError after all the work)
    matplotlib.rcParams["text.parse_math"] = False
    matplotlib.rcParams["text.usetex"] = False
    import matplotlib.pyplot as plt

    return plt


def png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def log_axes(ax, xlabel: str, ylabel: str, title: str, *, xbase: int = 10) -> None:
    """Log x (base `xbase`) and log y, labels, a small title, a light grid on both tick sets, a legend."""
    ax.set_xscale("log", base=xbase)
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
