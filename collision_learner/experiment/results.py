"""Results as files: JSON written atomically, and read back for a bench's --report-only."""

import json
import os
from pathlib import Path


def write_json(data, path: Path) -> None:
    """Atomically: a crash mid-write leaves the previous file, never a truncated one."""
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(data, indent=1))
    os.replace(temporary, path)


def stored_results(path: Path, parser) -> dict:
    """What a bench wrote to ``path``, for its --report-only; refused in one line where it has not run yet."""
    if not path.is_file():
        parser.error(f"argument --report-only: no {path} yet; run the bench first")
    return json.loads(path.read_text())
