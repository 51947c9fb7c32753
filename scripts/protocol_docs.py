"""Write the generated part of docs/protocol.md: every message's JSON schema, from twin.protocol.

    python scripts/protocol_docs.py          # rewrite docs/protocol.md from "## JSON schemas" on
    python scripts/protocol_docs.py --check  # exit 1 if it is out of date

The schemas are made from the messages' one declaration (msgspec Structs); the text above
that heading is written by hand.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from twin import protocol

DOCS = Path(__file__).resolve().parents[1] / "docs" / "protocol.md"
HEADING = "## JSON schemas"


def generated() -> str:
    return (f"{HEADING}\n\nJSON Schema (draft 2020-12) of every message, as `twin.protocol.SCHEMAS` holds them; "
            "generated from the declarations in `twin/protocol/` by `scripts/protocol_docs.py`.\n\n"
            f"{protocol.schemas_markdown()}\n"
            "## Hardware-mode messages\n\nThe bridge's messages (`twin.protocol.HW_SCHEMAS`), documented with "
            f"`omnitwin bridge`.\n\n{protocol.hw_schemas_markdown()}\n"
            "## Recorded commands\n\nWhat a recording's `omnitwin/<id>/cmd/<verb>` channels hold "
            f"(`twin.protocol.COMMAND_RECORD_SCHEMA`).\n\n```json\n"
            f"{json.dumps(protocol.COMMAND_RECORD_SCHEMA, indent=2)}\n```\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check that docs/protocol.md is up to date")
    args = parser.parse_args()
    text = DOCS.read_text()
    head = text[:text.index(HEADING)] if HEADING in text else text.rstrip() + "\n\n"
    new = head + generated()
    if args.check:
        return 0 if new == text else 1
    DOCS.write_text(new)
    print(f"wrote {DOCS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
