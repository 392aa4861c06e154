"""Learning-curve figures as plain SVG (no plotting library): one line per learner with a
shaded band, on linear axes with ticks. Pure Python."""

from __future__ import annotations

import math
from xml.sax.saxutils import escape

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"]


def _ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    if hi <= lo:
        hi = lo + 1.0
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=10 * mag)
    start = math.ceil(lo / step) * step
    out, v = [], start
    while v <= hi + 1e-9 * step:
        out.append(round(v, 10))
        v += step
    return out


def _fmt(v: float) -> str:
    if abs(v) >= 1000 and float(v).is_integer():
        return f"{v / 1000:g}k" if abs(v) < 1e6 else f"{v / 1e6:g}M"
    return f"{v:g}"


def curves(title: str, series: list[dict], refs: list[tuple[str, float]] = (), xlabel: str = "environment steps", ylabel: str = "evaluation return (IQM, 95% CI)") -> str:
    """`series`: dicts with `label`, `x`, `y`, `lo`, `hi` (equal-length lists)."""
    W, H, L, R, T, B = 720, 400, 70, 250, 36, 50
    xs = [x for s in series for x in s["x"]] or [0, 1]
    ys = [v for s in series for k in ("y", "lo", "hi") for v in s[k] if math.isfinite(v)] + [v for _, v in refs] or [0, 1]
    x0, x1 = min(xs), max(xs)
    y0, y1 = min(ys), max(ys)
    if x1 == x0:
        x1 = x0 + 1
    pad = 0.05 * (y1 - y0 if y1 > y0 else 1.0)
    y0, y1 = y0 - pad, y1 + pad

    def px(x):
        return L + (x - x0) / (x1 - x0) * (W - L - R)

    def py(y):
        return T + (y1 - y) / (y1 - y0) * (H - T - B)

    o = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">']
    o.append(f'<rect width="{W}" height="{H}" fill="white"/>')
    o.append(f'<text x="{(L + W - R) / 2}" y="20" text-anchor="middle" font-size="14">{escape(title)}</text>')
    for t in _ticks(x0, x1):
        o.append(f'<line x1="{px(t):.1f}" y1="{T}" x2="{px(t):.1f}" y2="{H - B}" stroke="#eee"/>')
        o.append(f'<text x="{px(t):.1f}" y="{H - B + 16}" text-anchor="middle">{_fmt(t)}</text>')
    for t in _ticks(y0, y1):
        o.append(f'<line x1="{L}" y1="{py(t):.1f}" x2="{W - R}" y2="{py(t):.1f}" stroke="#eee"/>')
        o.append(f'<text x="{L - 6}" y="{py(t) + 4:.1f}" text-anchor="end">{_fmt(t)}</text>')
    o.append(f'<rect x="{L}" y="{T}" width="{W - L - R}" height="{H - T - B}" fill="none" stroke="#333"/>')
    o.append(f'<text x="{(L + W - R) / 2}" y="{H - 12}" text-anchor="middle">{escape(xlabel)}</text>')
    o.append(f'<text transform="translate(16,{(T + H - B) / 2}) rotate(-90)" text-anchor="middle">{escape(ylabel)}</text>')
    for label, v in refs:
        o.append(f'<line x1="{L}" y1="{py(v):.1f}" x2="{W - R}" y2="{py(v):.1f}" stroke="#555" stroke-dasharray="6,4"/>')
        o.append(f'<text x="{L + 6}" y="{py(v) - 5:.1f}" fill="#555">{escape(label)}</text>')
    for i, s in enumerate(series):
        c = COLORS[i % len(COLORS)]
        if len(s["x"]) > 1:
            band = [(px(x), py(h)) for x, h in zip(s["x"], s["hi"])] + [(px(x), py(lo)) for x, lo in reversed(list(zip(s["x"], s["lo"])))]
            o.append('<polygon fill="{}" fill-opacity="0.2" stroke="none" points="{}"/>'.format(c, " ".join(f"{a:.1f},{b:.1f}" for a, b in band)))
            o.append('<polyline fill="none" stroke="{}" stroke-width="2" points="{}"/>'.format(c, " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in zip(s["x"], s["y"]))))
        for x, y in zip(s["x"], s["y"]):
            o.append(f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="2.5" fill="{c}"/>')
        ly = T + 16 + 36 * i
        o.append(f'<rect x="{W - R + 12}" y="{ly - 9}" width="14" height="10" fill="{c}"/>')
        for k, part in enumerate(s["label"].split("\n")):
            o.append(f'<text x="{W - R + 32}" y="{ly + 15 * k}">{escape(part)}</text>')
    o.append("</svg>")
    return "\n".join(o) + "\n"
