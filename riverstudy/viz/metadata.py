"""Provenance of figures: PNG text chunks with the config, seed, versions and inputs.

Every result file records its provenance (``docs/conventions.md``); for a PNG that is its ``tEXt`` chunks,
which image viewers ignore and ``PIL.Image.open(path).text`` reads back.
"""

from __future__ import annotations

import os

from riverstudy.io.provenance import provenance_attrs


def figure_metadata(config: dict | None, stage: str, **inputs) -> dict[str, str]:
    """Text fields for a figure: provenance attrs (config YAML included), the stage and its inputs."""
    seed = (config or {}).get("study", {}).get("seed")
    attrs = provenance_attrs(config, seed, stage=stage, **inputs)
    return {str(key): str(value) for key, value in attrs.items()}


def write_png_metadata(path: str | os.PathLike, metadata: dict[str, str]) -> None:
    """Rewrite the PNG at ``path`` (a temporary file of an atomic write) with ``metadata`` as text chunks."""
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    info = PngInfo()
    for key, value in metadata.items():
        info.add_itxt(key, value)  # iTXt: UTF-8, any length
    with Image.open(path) as image:
        image.load()
        image.save(path, format="PNG", pnginfo=info)
