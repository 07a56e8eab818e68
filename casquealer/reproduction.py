"""The reproduction report: every paper study's figures, numbers and the comparison with the paper.

:func:`write_report` turns the :class:`~casquealer.study.StudyResult` s of ``casquealer reproduce``
into ``report.md`` (figures linked) and ``report.html`` (self-contained, figures embedded), with
per study what casquealer computed, and one table **paper value | computed | difference |
tolerance | method** for every number the paper gives.
"""

from __future__ import annotations

import base64
import html
import time
from pathlib import Path
from typing import Sequence

from .study import Study, StudyResult

__all__ = ["write_report"]


def _rows(results: Sequence[StudyResult]):
    for r in results:
        for c in r.comparisons:
            yield r.name, c


def write_report(studies: Sequence[Study], results: Sequence[StudyResult], out: Path, quick: bool,
                 wall_time: float) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``out``; returns both paths."""
    out = Path(out)
    md = ["# casquealer: reproduction of the paper", "",
          f"*The influence of joints on friction induced vibration in brake squeal* -- generated "
          f"{time.strftime('%Y-%m-%d %H:%M')} ({'quick' if quick else 'full'} run, {wall_time:.1f} s).", "",
          "## Comparison with the paper", "",
          "| study | quantity | paper | computed | difference | tolerance | within | method |",
          "|---|---|---|---|---|---|---|---|"]
    for name, c in _rows(results):
        md.append(f"| {name} | {c.quantity} | {c.paper:g} | {c.computed:.6g} | {c.difference:+.3g} | {c.tolerance:g} | "
                  f"{'yes' if c.ok else '**no**'} | {c.method}{' (' + c.note + ')' if c.note else ''} |")
    md += ["", "## Studies", ""]
    for st, r in zip(studies, results):
        md += [f"### {st.title}", "", f"status: {'**failed**: ' + r.error if r.error else 'ok'}, {r.elapsed:.1f} s", ""]
        if r.error:
            md += ["```", r.summary, "```", ""]
            continue
        for f in r.files:
            p = Path(f)
            if p.suffix == ".png":
                md.append(f"![{p.name}]({p.relative_to(out).as_posix() if p.is_relative_to(out) else p})")
        md += ["", "```", r.summary, "```", ""]
    md_path = out / "report.md"
    md_path.write_text("\n".join(md))

    h = ["<!doctype html><html><head><meta charset='utf-8'><title>casquealer reproduction</title>",
         "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse}"
         "td,th{border:1px solid #ccc;padding:3px 6px;font-size:13px}img{max-width:100%}"
         ".no{color:#b00;font-weight:bold}pre{background:#f6f6f6;padding:6px;overflow-x:auto}</style></head><body>",
         "<h1>casquealer: reproduction of the paper</h1>",
         f"<p>{'quick' if quick else 'full'} run, {wall_time:.1f} s</p><h2>Comparison with the paper</h2>",
         "<table><tr><th>study</th><th>quantity</th><th>paper</th><th>computed</th><th>difference</th>"
         "<th>tolerance</th><th>within</th><th>method</th></tr>"]
    for name, c in _rows(results):
        h.append(f"<tr><td>{name}</td><td>{html.escape(c.quantity)}</td><td>{c.paper:g}</td><td>{c.computed:.6g}</td>"
                 f"<td>{c.difference:+.3g}</td><td>{c.tolerance:g}</td>"
                 f"<td class='{'' if c.ok else 'no'}'>{'yes' if c.ok else 'no'}</td><td>{html.escape(c.method)}</td></tr>")
    h.append("</table><h2>Studies</h2>")
    for st, r in zip(studies, results):
        h.append(f"<h3>{html.escape(st.title)}</h3><p>{'failed: ' + html.escape(r.error) if r.error else 'ok'}, "
                 f"{r.elapsed:.1f} s</p>")
        for f in r.files:
            p = Path(f)
            if p.suffix == ".png" and p.exists():
                data = base64.b64encode(p.read_bytes()).decode()
                h.append(f"<img alt='{p.name}' src='data:image/png;base64,{data}'>")
        h.append(f"<pre>{html.escape(r.summary)}</pre>")
    h.append("</body></html>")
    html_path = out / "report.html"
    html_path.write_text("\n".join(h))
    return md_path, html_path
