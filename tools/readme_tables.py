"""Write the README's generated tables (``results.parquet``'s columns, from the metric registry).

    .venv/bin/python tools/readme_tables.py          # rewrite README.md in place
    .venv/bin/python tools/readme_tables.py --check  # exit 1 if README.md is out of date
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from harness.sweep.columns import columns_markdown, replace_between_markers  # noqa: E402

README = ROOT / "README.md"


def main(argv: list[str]) -> int:
    text = README.read_text(encoding="utf-8")
    new = replace_between_markers(text, columns_markdown())
    if "--check" in argv:
        if new != text:
            print(f"{README} is out of date: run .venv/bin/python tools/readme_tables.py", file=sys.stderr)
            return 1
        return 0
    if new != text:
        README.write_text(new, encoding="utf-8")
        print(f"wrote {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
