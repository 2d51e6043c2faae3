"""The report's verdict: per scene and accuracy target, the cheapest configuration of each method
that meets it, and a sentence per method saying where it wins and where it breaks, all generated
from the bench results (never written by hand).

Targets are depth errors in scene units relative to the scene's size (its largest bounds extent),
with at most `MASK_TARGET` of the pixels' hit masks wrong: a verdict in scene units, since voxels
belong to whichever mesh seeded the reference.
"""

from __future__ import annotations

from ..methods import METHODS, label

TARGETS = (1e-3, 1e-4, 1e-5)  # depth error p99 / scene size
MASK_TARGET = 0.001  # mask mismatch, fraction of the image


def _meets(r: dict, target: float) -> bool:
    size = r.get("scene_size")
    err = r["metrics"]["depth"]["p99"]
    return (
        size is not None
        and err is not None
        and err <= target * size
        and r["metrics"]["mask"]["mismatch_fraction"] <= MASK_TARGET
    )


def column(r: dict) -> str:
    """A result's (method, backend) name: ``sphere``, ``sphere (glsl)`` (`methods.label`)."""
    return label(r["method"], r["params"].get("backend"))


def cheapest(results: list[dict], scene: str, name: str, target: float) -> dict | None:
    """The fastest result of `scene` by the method and backend `name` (`column`) that meets
    `target`, or None."""
    ok = [r for r in results if r["scene"] == scene and column(r) == name and _meets(r, target)]
    return min(ok, key=lambda r: r["kernel_ms"]) if ok else None


def _cell(r: dict | None) -> dict | None:
    if r is None:
        return None
    return {
        "params": r["params"],
        "ms": r["kernel_ms"],
        "vs_embree": r.get("vs_embree"),
        "vs_mitsuba": r.get("vs_mitsuba"),
    }


def verdict(bench: dict | None) -> dict | None:
    """{"targets", "scenes": [{name, best: {target: {method, ms, vs_embree, params} | None},
    methods: {method: {target: cell | None}}}], "sentences": {method: text}} or None without
    results (or results that carry no scene size: older files)."""
    if not bench:
        return None
    results = bench["results"]
    if not any(r.get("scene_size") for r in results):
        return None
    scenes = list(dict.fromkeys(r["scene"] for r in results))
    present = {column(r): r["method"] for r in results}  # (method, backend) -> method
    order = [label(m, b) for m in METHODS for b in METHODS[m].backends or [None]]
    methods = [c for c in order if c in present]
    out = []
    for sc in scenes:
        per = {m: {t: _cell(cheapest(results, sc, m, t)) for t in TARGETS} for m in methods}
        best = {}
        for t in TARGETS:
            cands = [
                (c["ms"], m, c)
                for m in methods
                if (c := per[m][t]) is not None and METHODS[present[m]].tracer
            ]
            best[t] = dict(min(cands)[2], method=min(cands)[1]) if cands else None
        out.append({"name": sc, "best": best, "methods": per})
    return {
        "targets": TARGETS,
        "mask_target": MASK_TARGET,
        "scenes": out,
        "sentences": {m: _sentence(m, present[m], out, results) for m in methods},
    }


def _sentence(name: str, method: str, scenes: list[dict], results: list[dict]) -> str:
    """Where the method (`name`: on its backend) wins (the targets and scenes where it is the
    cheapest tracer to meet them) and where it breaks (scenes where no configuration of it meets
    even the loosest target)."""
    t0 = TARGETS[0]
    wins = [
        (s["name"], t)
        for s in scenes
        for t in TARGETS
        if (s["best"][t] or {}).get("method") == name
    ]
    broke = [
        s["name"]
        for s in scenes
        if s["methods"][name][t0] is None
        and any(r["scene"] == s["name"] and column(r) == name for r in results)
    ]
    finest = {}
    for s in scenes:
        met = [t for t in TARGETS if s["methods"][name][t] is not None]
        if met:
            finest[s["name"]] = min(met)
    parts = []
    if METHODS[method].peer == "embree":
        parts.append(
            "the Embree peer on its own marching-cubes mesh (its hits and triangle normals judged "
            "against the certified depth)"
        )
    elif METHODS[method].peer == "mitsuba":
        parts.append(
            "the Mitsuba 3 peer: its sdfgrid shape on a grid of the scene, on the same rays (the root "
            "of the grid's trilinear interpolant, not refined on f)"
        )
    if wins:
        parts.append("cheapest tracer for " + ", ".join(f"{t:g} on {n}" for n, t in wins))
    if finest:
        parts.append("reaches " + ", ".join(f"{t:g} on {n}" for n, t in finest.items()))
    if broke:
        parts.append(f"misses even {t0:g} (or the {MASK_TARGET:.1%} mask) on " + ", ".join(broke))
    return f"{name}: " + ("; ".join(parts) if parts else "no configuration was measured") + "."


# the matrix cells' colours, as the page's stylesheet has them (templates/report.html, .m-*)
MATRIX_COLOURS = {
    "pass": "#cdeccd",
    "fail": "#f6c4c4",
    "known limit": "#d3def2",
    "cannot judge": "#e2e2e2",
    "not judged": "#ffffff",
    "not run": "#eeeeee",
}


def matrix_png(mat: dict, title: str) -> bytes:
    """The accuracy matrix (`html.matrix`) as a PNG: a row a scene, a column a method, each cell
    coloured by its outcome and labelled as on the page ("-": the method does not take the
    scene).  The report writes it beside index.html (verdict.png): the picture README shows."""
    from .. import plots

    plt = plots.pyplot()
    methods, rows = mat["methods"], mat["rows"]
    fig, ax = plt.subplots(figsize=(1.0 + 1.05 * len(methods), 0.6 + 0.26 * len(rows)), dpi=110)
    ax.set_axis_off()
    text = [[(r["cells"][m] or {}).get("label", "-") for m in methods] for r in rows]
    colours = [
        [MATRIX_COLOURS[c["outcome"]] if (c := r["cells"][m]) else "#f7f7f7" for m in methods]
        for r in rows
    ]
    tab = ax.table(
        cellText=text,
        cellColours=colours,
        rowLabels=[r["name"] for r in rows],
        colLabels=methods,
        loc="center",
        cellLoc="center",
    )
    tab.auto_set_font_size(False)
    tab.set_fontsize(7)
    tab.scale(1.0, 1.25)
    handles = [
        plt.Rectangle((0, 0), 1, 1, facecolor=c, edgecolor="#999") for c in MATRIX_COLOURS.values()
    ]
    ax.legend(
        handles,
        list(MATRIX_COLOURS),
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=len(MATRIX_COLOURS),
        fontsize=7,
        frameon=False,
    )
    ax.set_title(title, fontsize=8)
    return plots.png(fig)
