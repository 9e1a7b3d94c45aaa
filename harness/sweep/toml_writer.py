"""TOML text for sweep files: the one-task sweep that reproduces a task of a finished sweep."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return "nan" if math.isnan(f) else ("inf" if f > 0 else "-inf") if math.isinf(f) else repr(f)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def case_sweep_text(plan: dict, row: dict) -> str:
    """A one-task sweep file: the sweep's base and fixed keys, the task's swept values and seed."""
    sw = plan.get("sweep", {})
    base = sw.get("base", "")
    source = sw.get("source")
    if (base.endswith(".toml") or "/" in base) and source and not Path(base).is_absolute():
        base = str((Path(source).parent / base).resolve())
    fixed = dict(sw.get("set", {}))
    fixed.update({a["key"]: row.get(f"param.{a['key']}") for a in sw.get("axes", [])})
    fixed["seed"] = int(row["seed"])
    lines = [f"# Reproduces task {row['task_id']} of the sweep {sw.get('name', '?')!r}: its base, fixed keys,",
             "# swept values and seed. Run it with craneval sweep THIS_FILE --out DIR.",
             f"name = {json.dumps('case-' + row['task_id'])}", f"base = {json.dumps(base)}", "", "[set]"]
    lines += [f"{json.dumps(k)} = {toml_value(v)}" for k, v in fixed.items()]
    return "\n".join(lines) + "\n"
