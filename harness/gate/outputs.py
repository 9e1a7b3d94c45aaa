"""The gate's verdict as Markdown (for a CI summary) and as JUnit XML (for a CI test report)."""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from harness.gate.comparison import GateResult
from harness.io.atomic import write_bytes

_ORDER = {"worse": 0, "newly failing": 1, "better": 2, "not comparable": 3, "not significant": 4,
          "not measured": 5}


def _fmt(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.4g}"


def _cell(s: str) -> str:
    return str(s).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def render_markdown(result: GateResult, *, all_rows: bool = True) -> str:
    """A Markdown summary: verdict, counts, the test design notes, and one table row per comparison.

    Rows are ordered failing first; ``all_rows=False`` leaves out the ``not significant`` ones.
    """
    counts = result.counts
    lines = [f"## craneval gate: {result.verdict}", "",
             " · ".join([result.compared_text] + [f"{n} {s}" for s, n in counts.items() if n]), ""]
    for label, pv in (("baseline", result.baseline_provenance), ("candidate", result.candidate_provenance)):
        if pv is not None and (pv.commit or pv.seeds or pv.created_at):
            seeds = ", ".join(map(str, pv.seeds)) or "–"
            lines.append(f"- {label}: commit {pv.commit or '–'}, seeds {seeds}, made {pv.created_at or '–'}"
                         f"{' by ' + pv.created_by if pv.created_by else ''}")
    lines += [f"- {n}" for n in result.notes]
    lines += ["", "| status | condition | metric | unit | baseline median (n) | candidate median (n) "
                  "| Δ worse | threshold | p Holm | test | why |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = sorted(result.comparisons, key=lambda c: _ORDER[c.status])
    for c in rows:
        if not all_rows and c.status in ("not significant", "not measured"):
            continue
        p = c.p_better_holm if c.status == "better" else c.p_worse_holm
        lines.append("| " + " | ".join(_cell(x) for x in (
            f"**{c.status}**" if c.failing else c.status, c.condition_id, c.metric, c.unit,
            f"{_fmt(c.baseline_median)} ({c.n_baseline})", f"{_fmt(c.candidate_median)} ({c.n_candidate})",
            _fmt(c.delta_worse), _fmt(c.threshold), _fmt(p), c.test or "–", c.reason)) + " |")
    return "\n".join(lines) + "\n"

# characters XML 1.0 cannot carry at all, even escaped
_XML_INVALID = re.compile("[^\u0009\u000a\u000d\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _x(s) -> str:
    return _XML_INVALID.sub("?", str(s))


def render_junit(result: GateResult, *, suite_name: str = "craneval gate") -> str:
    """JUnit XML: one ``testcase`` per comparison; worse and newly failing are ``failure``, not
    comparable and not measured are ``skipped``. A gate that did not compare everything gets one
    more test case, ``gate.suite``/``comparable``, with an ``error``: an all-skipped report would
    read as a success in CI. Built with ElementTree, so every name and message is escaped."""
    counts = result.counts
    n_fail = counts["worse"] + counts["newly failing"]
    incomplete = not result.complete
    attrs = dict(name=_x(suite_name), tests=str(len(result.comparisons) + incomplete), failures=str(n_fail),
                 errors=str(int(incomplete)), skipped=str(counts["not comparable"] + counts["not measured"]))
    root = ET.Element("testsuites", attrs)
    suite = ET.SubElement(root, "testsuite", attrs)
    props = ET.SubElement(suite, "properties")
    for k, v in (("alpha", f"{result.alpha:g}"), ("holm_m", str(result.n_tests))):
        ET.SubElement(props, "property", name=k, value=v)
    for c in result.comparisons:
        case = ET.SubElement(suite, "testcase", classname=_x(f"gate.{c.condition_id}"), name=_x(c.metric), time="0")
        u = "" if c.unit in ("", "1") else f" {c.unit}"
        detail = (f"status: {c.status}\nwhy: {c.reason}\nbaseline median {_fmt(c.baseline_median)}{u} "
                  f"(n={c.n_baseline}), candidate median {_fmt(c.candidate_median)}{u} (n={c.n_candidate})\n"
                  f"delta worse {_fmt(c.delta_worse)}{u}, threshold {_fmt(c.threshold)}{u}\n"
                  f"test {c.test or '-'}: p {_fmt(c.p_worse)}, Holm {_fmt(c.p_worse_holm)}, floor {_fmt(c.p_floor)}")
        if c.failing:
            el = ET.SubElement(case, "failure", type=c.status, message=_x(f"{c.status}: {c.reason}"))
            el.text = _x(detail)
        elif c.status in ("not comparable", "not measured"):
            ET.SubElement(case, "skipped", message=_x(f"{c.status}: {c.reason}"))
        else:
            ET.SubElement(case, "system-out").text = _x(detail)
    if incomplete:
        case = ET.SubElement(suite, "testcase", classname="gate.suite", name="comparable", time="0")
        ET.SubElement(case, "error", type="not comparable",
                      message=_x(f"{result.compared_text} comparisons; the gate cannot pass on what it did not "
                                 f"compare (regenerate the baseline, or gate the suite it was made from)"))
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_markdown(path: str | Path, result: GateResult, **kwargs) -> None:
    """Write :func:`render_markdown` atomically."""
    write_bytes(path, render_markdown(result, **kwargs).encode("utf-8"))


def write_junit(path: str | Path, result: GateResult) -> None:
    """Write :func:`render_junit` atomically."""
    write_bytes(path, render_junit(result).encode("utf-8"))
