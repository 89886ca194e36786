"""Reading a JSON object a stage takes as input (a method's diagnostics), with the user-facing errors.

Kept apart from ``riverstudy.stage`` (in every stage's code closure) so that only the stages that
read such files re-run when it changes (``riverstudy.io.provenance.stage_code_digest``).
"""

from __future__ import annotations

import json
from pathlib import Path

from riverstudy.stage import StageError


def read_json_object(path, what: str) -> dict:
    """The JSON object in ``path`` (a stage input named ``what`` in the errors): a missing file, text that
    is not JSON, or JSON that is not an object is refused with the path and what is wrong."""
    try:
        content = json.loads(Path(path).read_text())
    except FileNotFoundError as err:
        raise FileNotFoundError(f"{what} {path} does not exist") from err
    except json.JSONDecodeError as err:
        raise StageError(f"{what} {path} is not valid JSON: {err}") from err
    if not isinstance(content, dict):
        raise StageError(f"{what} {path} must hold a JSON object, got {type(content).__name__}")
    return content
