"""python -m qsmc.scenario [--update-docs | --json-schema]: the generated docs of the scenario keys
(docs/scenarios.md's table, docs/scenario.schema.json), from the models of qsmc/config.py."""

import sys
from pathlib import Path

from ..output import write_text
from .docs import json_schema_text, reference_table, update_doc

docs = Path(__file__).resolve().parent.parent.parent / "docs"
if sys.argv[1:] == ["--update-docs"]:
    doc = docs / "scenarios.md"
    print(f"{doc}: {'updated' if update_doc(doc) else 'up to date'}")
    js = docs / "scenario.schema.json"
    new = json_schema_text()
    if not js.exists() or js.read_text(encoding="utf-8") != new:
        write_text(js, new)
        print(f"{js}: updated")
elif sys.argv[1:] == ["--json-schema"]:
    print(json_schema_text(), end="")
else:
    print(reference_table(), end="")
