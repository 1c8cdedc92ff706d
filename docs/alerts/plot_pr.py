#!/usr/bin/env python3
"""Precision-recall of the model's alerts over the probability threshold (k / N, k = 1..N),
with cv_cpa's single point, per split and level, drawn as a plain SVG (no plotting library
needed) from the `alerts-eval --sweep` outputs next to this script:

    python3 docs/alerts/plot_pr.py   # writes docs/alerts/pr.svg

recall: share of loss-of-well-clear (or NMAC) events warned of; precision: share of raised
alerts followed by a loss within 120 s.
"""
import json
import pathlib

here = pathlib.Path(__file__).parent
splits = ["7days1", "7days2", "7days3"]
colours = {"7days1": "#1f77b4", "7days2": "#d62728", "7days3": "#2ca02c"}
levels = ["advisory", "caution", "warning"]
W, H, M = 300, 300, 45  # panel size and margin
out = []
width = len(levels) * (W + M) + M
height = H + 2 * M + 40
out.append(f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="11">')
out.append(f'<rect width="{width}" height="{height}" fill="white"/>')
for li, level in enumerate(levels):
    x0, y0 = M + li * (W + M), M
    def px(recall, precision):
        return x0 + recall * W, y0 + H - precision * H
    out.append(f'<rect x="{x0}" y="{y0}" width="{W}" height="{H}" fill="none" stroke="#444"/>')
    for t in range(0, 11, 2):
        v = t / 10
        gx, gy = px(v, v)
        out.append(f'<line x1="{gx}" y1="{y0}" x2="{gx}" y2="{y0 + H}" stroke="#ddd"/>')
        out.append(f'<line x1="{x0}" y1="{gy}" x2="{x0 + W}" y2="{gy}" stroke="#ddd"/>')
        out.append(f'<text x="{gx}" y="{y0 + H + 14}" text-anchor="middle">{v:.1f}</text>')
        out.append(f'<text x="{x0 - 4}" y="{gy + 4}" text-anchor="end">{v:.1f}</text>')
    first = json.loads((here / "7days1-test.json").read_text())["levels"][level]
    vol = first["volume"]
    title = f'{level}: p &#8805; threshold within {first["max_time_to_loss_s"]} s, {vol["horizontal_m"] / 0.3048:.0f} ft / {vol["vertical_m"] / 0.3048:.0f} ft'
    out.append(f'<text x="{x0 + W / 2}" y="{y0 - 8}" text-anchor="middle" font-weight="bold">{title}</text>')
    out.append(f'<text x="{x0 + W / 2}" y="{y0 + H + 30}" text-anchor="middle">recall (events warned of)</text>')
    if li == 0:
        out.append(f'<text x="{x0 - 32}" y="{y0 + H / 2}" text-anchor="middle" transform="rotate(-90 {x0 - 32} {y0 + H / 2})">precision (alerts followed by a loss)</text>')
    for split in splits:
        lv = json.loads((here / f"{split}-test.json").read_text())["levels"][level]
        c = colours[split]
        pts = [(r["recall"], r["precision"], r["min_probability"]) for r in lv["model_sweep"] if r["recall"] is not None and r["precision"] is not None]
        if pts:
            path = " ".join(f"{px(r, p)[0]:.1f},{px(r, p)[1]:.1f}" for r, p, _ in pts)
            out.append(f'<polyline points="{path}" fill="none" stroke="{c}" stroke-width="1.5"/>')
            for r, p, th in pts:
                x, y = px(r, p)
                out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="3" fill="{c}"/>')
                out.append(f'<text x="{x + 4:.1f}" y="{y - 4:.1f}" fill="{c}" font-size="9">{th:.1f}</text>')
        cv = lv["cv_cpa"]
        if cv["recall"] is not None and cv["precision"] is not None:
            x, y = px(cv["recall"], cv["precision"])
            out.append(f'<rect x="{x - 4:.1f}" y="{y - 4:.1f}" width="8" height="8" fill="none" stroke="{c}" stroke-width="2"/>')
# legend
lx, ly = M, H + 2 * M + 20
for i, split in enumerate(splits):
    out.append(f'<circle cx="{lx + i * 90}" cy="{ly}" r="4" fill="{colours[split]}"/><text x="{lx + i * 90 + 8}" y="{ly + 4}">{split} test</text>')
out.append(f'<text x="{lx + 290}" y="{ly + 4}">dots: model at threshold (label); squares: cv_cpa; present never warns before a loss (recall 0)</text>')
out.append("</svg>")
(here / "pr.svg").write_text("\n".join(out) + "\n")
