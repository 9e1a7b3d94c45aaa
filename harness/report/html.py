"""Shared HTML and plotting helpers of the report pages: the base CSS, escaping, numbers, image tags,
slugs and matplotlib's pyplot on the Agg backend."""
from __future__ import annotations

import html
import math
import re


def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", text).strip("-").lower()

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#1d2733;background:#f6f7f9}
main{max-width:1180px;margin:0 auto;padding:24px 28px 60px;background:#fff;min-height:100vh}
h1{font-size:1.55em;margin:0 0 .2em}h2{font-size:1.2em;margin:2em 0 .6em;border-bottom:2px solid #e3e7ec;
padding-bottom:.25em}h3{font-size:1em;margin:1.4em 0 .4em}
p,li{line-height:1.45}.meta{color:#5a6673;font-size:.9em}
table{border-collapse:collapse;margin:.6em 0;font-size:.88em;width:100%}
th,td{border-bottom:1px solid #e3e7ec;padding:5px 8px;text-align:left;vertical-align:top}
th{background:#f0f3f6;font-weight:600}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.ok{color:#1e8449}.bad{color:#b03a2e}.warn{color:#a04000}
.banner{padding:8px 12px;border-radius:4px;border:1px solid currentColor;background:#fdf2f0}
img{max-width:100%;height:auto;border:1px solid #e3e7ec;border-radius:4px;display:block;margin:.5em 0}
code{background:#f0f3f6;padding:1px 4px;border-radius:3px;font-size:.9em;word-break:break-all}
pre{background:#f0f3f6;padding:8px 10px;border-radius:4px;overflow-x:auto;font-size:.85em;white-space:pre-wrap;
word-break:break-all}
details{margin:.5em 0}summary{cursor:pointer;color:#1f6fb2}
nav a{margin-right:14px;color:#1f6fb2;text-decoration:none}nav{margin:.8em 0 0;font-size:.92em}
.case{border:1px solid #e3e7ec;border-radius:6px;padding:10px 14px;margin:14px 0}
"""


def escape(x) -> str:
    return html.escape(str(x), quote=True)


def num(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def img_tag(src: str, alt: str, width: int | None = None) -> str:
    w = f' width="{width}"' if width else ""
    return f'<img src="{escape(src)}" alt="{escape(alt)}" loading="lazy"{w}>'
