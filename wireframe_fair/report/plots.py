"""Curvature plots and 3-D curvature combs, before and after fairing (the report layer).

matplotlib is imported here only, and only its object API with the Agg canvas is used
(no pyplot, no global backend switch), so plotting works headless and never touches a
user's interactive session. File names are deterministic, PNG metadata carries no
version or date, so the same run writes the same files.

``curves`` is the list of curve dicts given to :func:`wireframe_fair.report.record.make_report`
(keys ``name``, ``before``, ``after``; geometry NurbsData or BSplineCurve). A chain is a
list of ``(curve index, reversed)`` pairs: G1-joined curves in order, ``reversed`` when
a curve runs against the chain's direction; :class:`wireframe_fair.model.graph.Chain` values
(``curves``, ``reversed``) are accepted as they are.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from ..curves import evaluation
from ..quality import metrics

__all__ = ["chain_profile", "plot_curvature_chains", "plot_combs_3d", "plot_all", "page_paths",
           "CHAINS_PER_PAGE", "MAX_PAGES"]

#: Chains per curvature PNG, and PNGs at most (the least fair chains are kept).
CHAINS_PER_PAGE = 6
MAX_PAGES = 4
DPI = 80
BEFORE = dict(color="0.55", lw=1.0, label="before")
AFTER = dict(color="tab:blue", lw=1.3, label="after")
_META = {"Software": None}


def _save(fig: Figure, path) -> Path:
    path = Path(path)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI, metadata=_META)
    return path


def page_paths(path, pages: int) -> list[Path]:
    """``plot.png, plot_2.png, ...`` for ``pages`` pages."""
    path = Path(path)
    return [path if i == 0 else path.with_name(f"{path.stem}_{i + 1}{path.suffix}")
            for i in range(pages)]


# --------------------------------------------------------------------------- chains


def _profiles(curves, chains, state, samples):
    """``{curve index: (s, k)}`` for every curve in ``chains``, in state 'before'/'after'."""
    used = sorted({i for c in chains for i, _ in c})
    return {i: metrics.curvature_profile(curves[i][state], samples, newton=0) for i in used}


#: relative curvature difference at a join below which the chain's line runs through it
G2_LINE_REL = 1e-6


def chain_profile(profiles, chain):
    """``(s, k, joins)``: curvature along the chain, arc length from its start, and the
    arc lengths of the interior joins. NaN breaks the line at a join where the curvature
    jumps; a curvature-continuous (G2) join shows as one line."""
    s_all, k_all, joins, offset, last = [], [], [], 0.0, None
    for index, rev in chain:
        s, k = profiles[index]
        L = float(s[-1])
        if rev:
            s, k = L - s[::-1], k[::-1]
        if last is not None and not abs(k[0] - last) <= G2_LINE_REL * max(abs(k[0]), abs(last), 1e-300):
            s_all.append([np.nan])
            k_all.append([np.nan])
        s_all.append(offset + s)
        k_all.append(k)
        last = float(k[-1])
        offset += L
        joins.append(offset)
    return np.concatenate(s_all), np.concatenate(k_all), joins[:-1]


def _chain_badness(profiles, chain):
    """Ranking key: ``int (dk/ds)^2 ds`` of the chain after fairing, estimated from the
    sampled profiles as ``sum (dk)^2 / ds`` (least fair first)."""
    total = 0.0
    for i, _ in chain:
        s, k = profiles[i]
        ds = np.diff(s)
        total += float(np.sum(np.diff(k) ** 2 / np.where(ds > 0, ds, np.inf)))
    return total


def _as_pairs(chain) -> list[tuple[int, bool]]:
    """``[(index, reversed), ...]`` from such a list or a :class:`graph.Chain`-like value
    (attributes ``curves`` and ``reversed``)."""
    if hasattr(chain, "curves") and hasattr(chain, "reversed"):
        return [(int(i), bool(r)) for i, r in zip(chain.curves, chain.reversed)]
    return [(int(i), bool(r)) for i, r in chain]


def _chain_title(curves, chain, width=90):
    names = " > ".join(str(curves[i].get("name") or f"#{i}") + ("(r)" if r else "")
                       for i, r in chain)
    return names if len(names) <= width else names[: width - 3] + "..."


def _select_chains(after, chains, limit):
    if len(chains) <= limit:
        return list(range(len(chains))), ""
    order = sorted(range(len(chains)), key=lambda c: -_chain_badness(after, chains[c]))
    note = f" (the {limit} least fair of {len(chains)} chains by int (dk/ds)^2 ds after)"
    return sorted(order[:limit]), note


def plot_curvature_chains(curves, chains, path, samples: int = 200, unit: str = "",
                          per_page: int = CHAINS_PER_PAGE, max_pages: int = MAX_PAGES) -> list[Path]:
    """Curvature ``k(s)`` before (grey) and after (blue) for every chain, one subplot
    per chain, joins marked by dotted lines; ``per_page`` chains per PNG, at most
    ``max_pages`` PNGs (then the least fair chains are shown). Returns the PNG paths
    (``path``, ``path_2``, ...)."""
    chains = [_as_pairs(c) for c in chains]
    for c in chains:
        for i, _ in c:
            if not 0 <= i < len(curves):
                raise ValueError(f"chain refers to curve {i}, but there are {len(curves)} curves")
    if not chains:
        raise ValueError("no chains to plot")
    after = _profiles(curves, chains, "after", samples)
    shown, note = _select_chains(after, chains, per_page * max_pages)
    before = _profiles(curves, [chains[c] for c in shown], "before", samples)
    pages = [shown[i:i + per_page] for i in range(0, len(shown), per_page)]
    out = []
    for page_no, (page, p) in enumerate(zip(pages, page_paths(path, len(pages)))):
        title = f"Curvature along chains, page {page_no + 1}/{len(pages)}{note}"
        out.append(_chain_page(curves, (before, after), [chains[c] for c in page], page, p,
                               unit, title))
    return out


def _clip_to_after(ax, k_before, k_after, ratio=4.0) -> bool:
    """k axis from 0; zoomed onto the faired curve when the input curvature is more than
    ``ratio`` times larger (noisy input would flatten the result to a line). Returns
    whether the input curve was clipped."""
    kb, ka = np.nanmax(k_before), np.nanmax(k_after)
    clipped = bool(ka > 0 and kb > ratio * ka)
    top = 1.5 * ka if clipped else 1.1 * max(kb, ka)
    ax.set_ylim(0.0, top if top > 0 else 1.0)
    ax.ticklabel_format(axis="y", useOffset=False)
    return clipped


def _chain_page(curves, profiles, chains, numbers, path, unit, title):
    height = 0.7 + 1.9 * len(chains)
    fig = Figure(figsize=(10, height))
    axes = fig.subplots(len(chains), 1, squeeze=False)[:, 0]
    fig.subplots_adjust(left=0.08, right=0.98, top=1 - 0.65 / height, bottom=0.4 / height,
                        hspace=0.6)
    for ax, chain, number in zip(axes, chains, numbers):
        (s0, k0, _), (s1, k1, joins) = (chain_profile(p, chain) for p in profiles)
        ax.plot(s0, k0, **BEFORE)
        ax.plot(s1, k1, **AFTER)
        for x in joins:
            ax.axvline(x, color="tab:red", ls=":", lw=0.9)
        clipped = _clip_to_after(ax, k0, k1)
        ax.set_title(f"chain {number}: {_chain_title(curves, chain)}"
                     + ("  (before clipped)" if clipped else ""), fontsize=8, loc="left")
        ax.set_ylabel(f"k [1/{unit}]" if unit else "k", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel(f"arc length s [{unit}]" if unit else "arc length s", fontsize=8)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


# --------------------------------------------------------------------------- combs


def _polyline(curve, m=96):
    return evaluation.derivatives3(curve, evaluation.span_params(curve, m))[0]


def _comb(curve, teeth):
    """Comb roots and curvature vectors at >= ``teeth`` parameters spread over the spans
    (zero teeth where the curvature is undefined)."""
    u = evaluation.span_params(curve, teeth)
    kvec = evaluation.curvature_vectors(curve, u)
    return evaluation.derivatives3(curve, u)[0], np.nan_to_num(kvec, nan=0.0, posinf=0.0, neginf=0.0)


def _scale(combs, size, fraction):
    k = np.concatenate([np.linalg.norm(v, axis=1) for _, v in combs]) if combs else np.zeros(1)
    ref = float(np.percentile(k, 95)) if k.size else 0.0
    return fraction * size / ref if ref > 0 else 0.0


def _comb_segments(combs, scale, cap):
    teeth, tips = [], []
    for p, v in combs:
        d = -v * scale  # the comb points away from the centre of curvature
        n = np.linalg.norm(d, axis=1, keepdims=True)
        d = np.where(n > cap, d * cap / np.maximum(n, 1e-300), d)
        teeth.append(np.stack([p, p + d], axis=1))
        tips.append(np.stack([p[:-1] + d[:-1], p[1:] + d[1:]], axis=1))
    return np.concatenate(teeth), np.concatenate(tips)


def _draw_network(ax, polylines, combs, scale, cap, lo, hi, title):
    ax.add_collection3d(Line3DCollection(polylines, colors="k", linewidths=1.0))
    if scale > 0:
        teeth, tips = _comb_segments(combs, scale, cap)
        ax.add_collection3d(Line3DCollection(teeth, colors="tab:orange", linewidths=0.4))
        ax.add_collection3d(Line3DCollection(tips, colors="tab:red", linewidths=0.6))
    span = np.maximum(hi - lo, 0.05 * np.max(hi - lo))
    c, r = 0.5 * (lo + hi), 0.5 * span * 1.05 + 0.5 * cap
    ax.set_xlim(c[0] - r[0], c[0] + r[0])
    ax.set_ylim(c[1] - r[1], c[1] + r[1])
    ax.set_zlim(c[2] - r[2], c[2] + r[2])
    ax.set_box_aspect(tuple(r / r.max()))  # true proportions (flat axes kept visible)
    ax.set_title(title, fontsize=9)
    ax.tick_params(labelsize=6)


def plot_combs_3d(curves_before, curves_after, path, teeth: int = 40,
                  fraction: float | None = None) -> Path:
    """3-D view of the network before (left) and after (right) with curvature combs:
    teeth ``-k N * scale`` at >= ``teeth`` points per curve spread over its knot spans
    (at least 2 a span: combs show every span), one scale for both views, set so that
    the 95th percentile of ``k`` *after* draws ``fraction`` of the model size (default
    ``0.08 min(1, sqrt(20 / curves))``: big networks get shorter combs); longer teeth
    (spikes, noisy input) are clipped at twice that."""
    if len(curves_before) != len(curves_after):
        raise ValueError(f"{len(curves_before)} curves before but {len(curves_after)} after")
    if fraction is None:
        fraction = 0.08 * min(1.0, float(np.sqrt(20.0 / max(len(curves_after), 1))))
    lines = {s: [_polyline(c) for c in cs] for s, cs in (("b", curves_before), ("a", curves_after))}
    pts = np.vstack(lines["b"] + lines["a"]) if curves_before else np.zeros((1, 3))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    size = float(np.linalg.norm(hi - lo)) or 1.0
    combs = {s: [_comb(c, teeth) for c in cs] for s, cs in (("b", curves_before), ("a", curves_after))}
    scale = _scale(combs["a"], size, fraction) or _scale(combs["b"], size, fraction)
    fig = Figure(figsize=(11, 5.2))
    for pos, (s, title) in enumerate((("b", "before"), ("a", "after"))):
        ax = fig.add_subplot(1, 2, pos + 1, projection="3d")
        _draw_network(ax, lines[s], combs[s], scale, 2 * fraction * size, lo, hi,
                      f"{title}: {len(curves_before)} curves, curvature combs")
    fig.subplots_adjust(left=0.0, right=1.0, top=0.94, bottom=0.02, wspace=0.02)
    return _save(fig, path)


# --------------------------------------------------------------------------- all


def plot_all(curves, chains, outdir, unit: str = "") -> list[Path]:
    """All plots of a run into ``outdir`` (created): ``curvature_chains*.png`` and
    ``combs_3d.png``. ``chains=None`` plots every curve as its own chain."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    if not curves:
        return []
    if chains is None or len(chains) == 0:
        chains = [[(i, False)] for i in range(len(curves))]
    paths = plot_curvature_chains(curves, chains, outdir / "curvature_chains.png", unit=unit)
    paths.append(plot_combs_3d([c["before"] for c in curves], [c["after"] for c in curves],
                               outdir / "combs_3d.png"))
    return paths
