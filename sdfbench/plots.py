"""matplotlib without a display, one way for every plot: `pyplot()` gives pyplot on the Agg
backend, `png(fig)` the figure as PNG bytes (and closes it)."""

from __future__ import annotations

import io


def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def png(fig) -> bytes:
    import matplotlib.pyplot as plt
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()
