"""Write the generated parts of the docs: every message's JSON schema in docs/protocol.md, from
twin.protocol, and the access rules of the secure profile in docs/security.md, from
twin.infra.security.

    python scripts/protocol_docs.py          # rewrite both from their generated headings on
    python scripts/protocol_docs.py --check  # exit 1 if either is out of date

The schemas are made from the messages' one declaration (msgspec Structs), the rules from the
one table of grants; the text above each heading is written by hand.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from twin import protocol
from twin.infra import security

DOCS = Path(__file__).resolve().parents[1] / "docs" / "protocol.md"
HEADING = "## JSON schemas"
SECURITY_DOCS = DOCS.with_name("security.md")
RULES_HEADING = "## The rules as shipped"
RULES_INTRO = ("Generated from `twin.infra.security.GRANTS` by `scripts/protocol_docs.py`. Each grant becomes\n"
               "Zenoh rules for both directions (a subscription lets the puts flow out to it, a query its\n"
               "replies), by certificate common name, everything else denied.\n\n")


def generated() -> str:
    return (f"{HEADING}\n\nJSON Schema (draft 2020-12) of every message, as `twin.protocol.SCHEMAS` holds them; "
            "generated from the declarations in `twin/protocol/` by `scripts/protocol_docs.py`.\n\n"
            f"{protocol.schemas_markdown()}\n"
            "## Hardware-mode messages\n\nThe bridge's messages (`twin.protocol.HW_SCHEMAS`), documented with "
            f"`omnitwin bridge`.\n\n{protocol.hw_schemas_markdown()}\n"
            "## Recorded commands\n\nWhat a recording's `omnitwin/<id>/cmd/<verb>` channels hold "
            f"(`twin.protocol.COMMAND_RECORD_SCHEMA`).\n\n```json\n"
            f"{json.dumps(protocol.COMMAND_RECORD_SCHEMA, indent=2)}\n```\n")


def rules() -> str:
    return f"{RULES_HEADING}\n\n{RULES_INTRO}{security.rules_markdown()}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check that the generated parts are up to date")
    args = parser.parse_args()
    stale = 0
    for path, heading, part in ((DOCS, HEADING, generated()), (SECURITY_DOCS, RULES_HEADING, rules())):
        text = path.read_text()
        head = text[:text.index(heading)] if heading in text else text.rstrip() + "\n\n"
        new = head + part
        if args.check:
            stale += new != text
            continue
        path.write_text(new)
        print(f"wrote {path}")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
