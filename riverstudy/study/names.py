"""Names of the study's products and labels: the variant grammar and the method stems.

Variants: a name followed by ``@key=value`` parts is the same product made with swept config
keys changed (``B@groups=8``, ``bend@strength=2``). Each key is carried only by the products
that depend on it (``PRODUCT_KEYS``), so sweep points share every product they can: the
terrain carries the strength, the target run its radius, method A its lattice, method B its
target radius and groups, method C its target radius, the high-res runs and every method the
high-res radius (a scaling level). A corrected method (A+, B+) is its method's stem with ``-plus``.
"""

from __future__ import annotations

import itertools
import re

from riverstudy.study.sweeps import SWEEP_KEYS, SWEPT_KEYS

VARIANT = r"(@[a-z_]+=[-+0-9.eE]+)*"  # wildcard pattern of the '@key=value' parts
PRODUCTS = ("terrain", "low", "medium", "high", "A", "B", "B-flow", "C")  # the products a sweep varies
PRODUCT_KEYS = {product: tuple(key.name for key in SWEPT_KEYS if product in key.products) for product in PRODUCTS}

# method label -> file stem (labels appear in tables; stems are safe in paths)
METHOD_STEMS = {"A": "A", "B": "B", "B-flow": "B-flow", "A+": "A-plus", "B+": "B-plus", "C": "C", "C+": "C-plus"}
BASELINE_LABELS = {"low": "low-res", "medium": "medium-res", "floor": "noise floor",
                   "truth": "ground truth"}  # 'truth': a level's ground truth against the finest level's
PLUS = "-plus"  # stem suffix of a corrected method
FLOOR = "floor"  # the noise floor: the first two ground-truth seeds against each other
FLOOR_PAIR = re.compile(r"^floor-(\d+)-(\d+)$")  # a further pair of ground-truth seeds: floor-<truth>-<other>


REPLICATE = re.compile(r"^(.+)-r(\d+)$")  # '<stem>-r<seed>': the product made from inputs of another seed
REPLICATE_PATTERN = r"(-r\d+)?"  # its wildcard pattern, after the method name and before '-plus'


def replicate_stem(stem: str, seed: int) -> str:
    """'A' -> 'A-r11', 'B-plus' -> 'B-r11-plus': a label's replicate from inputs of emitter seed ``seed``."""
    corrected = is_corrected(stem)
    return f"{core_stem(stem)}-r{int(seed)}" + (PLUS if corrected else "")


def split_replicate(stem: str) -> tuple[str, int | None]:
    """'B-r11-plus' -> ('B-plus', 11); a stem without a replicate part -> (stem, None)."""
    match = REPLICATE.match(core_stem(str(stem)))
    if not match:
        return str(stem), None
    return match[1] + (PLUS if is_corrected(stem) else ""), int(match[2])


def floor_stems(seeds) -> list[str]:
    """Stems of the noise-floor comparisons of every pair of ground-truth ``seeds``: 'floor' for the
    first two (the study's noise floor of before), 'floor-<a>-<b>' (seed b against seed a) for the rest."""
    pairs = list(itertools.combinations(seeds, 2))
    return [FLOOR] + [f"floor-{a}-{b}" for a, b in pairs[1:]]


def floor_pair(stem: str) -> tuple[int, int] | None:
    """(truth seed, other seed) of a 'floor-<a>-<b>' stem; None for any other stem (also 'floor')."""
    match = FLOOR_PAIR.match(str(stem))
    return (int(match[1]), int(match[2])) if match else None


def split_variant(name) -> tuple[str, dict[str, str]]:
    """'B@groups=8@target_radius=0.03' -> ('B', {'groups': '8', 'target_radius': '0.03'})."""
    base, *parts = str(name).split("@")
    return base, dict(part.split("=", 1) for part in parts)


def variant(base: str, values: dict, product: str) -> str:
    """The name of ``product`` built from ``base`` with the sweep ``values`` it depends on."""
    parts = "".join(f"@{key}={values[key]}" for key in PRODUCT_KEYS[product] if key in values)
    return f"{base}{parts}"


def set_arguments(name: str, deformation: str = "") -> str:
    """``--set`` options for the overrides a variant name carries."""
    _, values = split_variant(name)
    return " ".join(
        f"--set {SWEEP_KEYS[key].format(deformation=deformation)}={value}" for key, value in values.items()
    )


def core_stem(stem: str) -> str:
    """The method a corrected variant ('<stem>-plus') runs before correcting."""
    return stem.removesuffix(PLUS)


def is_corrected(stem: str) -> bool:
    return stem.endswith(PLUS)


def method_of(stem: str) -> str:
    """'B@groups=8-plus' -> 'B', 'B-r11' -> 'B' (the method or baseline a stem names, without variant
    or replicate parts)."""
    return split_variant(core_stem(split_replicate(stem)[0]))[0]


def is_method(stem: str) -> bool:
    return method_of(stem) in METHOD_STEMS.values()


def correct_option(stem: str) -> str:
    return "--correct" if is_corrected(stem) else ""


def method_stem(method: str, values: dict) -> str:
    """The stem of a method label ('A', 'B+', ...) made with the sweep ``values`` it depends on."""
    core = method.removesuffix("+")
    stem = variant(core, values, core)
    return stem + PLUS if method.endswith("+") else stem


def display(name) -> str:
    """Names in tables write overrides as 'key~value' ('=' separates LABEL=VALUE arguments)."""
    return str(name).replace("=", "~")


def label_of(deformation: str, stem: str) -> str:
    """Display label in tables: '<terrain>/<method or baseline>[@key~value]'; a replicate ('-r<seed>')
    has its label's name: the summary pools them."""
    stem = split_replicate(stem)[0]
    base, values = split_variant(core_stem(stem))
    pair = floor_pair(base)
    if pair:
        name = f"{BASELINE_LABELS[FLOOR]} {pair[0]}-{pair[1]}"
    else:
        name = base + ("+" if is_corrected(stem) else "") if is_method(stem) else BASELINE_LABELS[base]
    return display(f"{deformation}/{name}" + "".join(f"@{k}={v}" for k, v in values.items()))
