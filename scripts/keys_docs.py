"""Write what flesh.keys derives for editors and readers: flesh/flesh.schema.json (the JSON
Schema of a layer description; taplo / Even Better TOML: ``#:schema`` or a taplo.toml
association) and the README's key table between its markers.

    python scripts/keys_docs.py          # write both
    python scripts/keys_docs.py --check  # exit 1 if either is stale
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flesh.keys import json_schema, markdown_table  # noqa: E402

SCHEMA = ROOT / "flesh" / "flesh.schema.json"
README = ROOT / "README.md"
BEGIN, END = "<!-- keys:begin (scripts/keys_docs.py) -->", "<!-- keys:end -->"


def schema_text() -> str:
    return json.dumps(json_schema(), indent=2) + "\n"


def readme_text() -> str:
    text = README.read_text(encoding="utf-8")
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[:a] + "\n" + markdown_table() + "\n" + text[b:]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    stale = [p for p, t in ((SCHEMA, schema_text()), (README, readme_text()))
             if not p.is_file() or p.read_text(encoding="utf-8") != t]
    if "--check" in argv:
        for p in stale:
            print(f"{p.relative_to(ROOT)} is stale: run python scripts/keys_docs.py")
        return 1 if stale else 0
    SCHEMA.write_text(schema_text(), encoding="utf-8")
    README.write_text(readme_text(), encoding="utf-8")
    print(f"wrote {SCHEMA.relative_to(ROOT)} and the table in {README.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
