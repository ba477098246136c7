"""The spoken vocabulary shared by the participant simulator and the keyword
classifier: attribute synonyms and deictic words, in one place.

Canonical attribute values are the block catalogue's words
(robot_assets.catalog.COLOURS, SHAPES, SIZES); each canonical word is also its
own spelling and is not repeated in SYNONYMS.  Generic nouns ("block", "one",
"piece") are deliberately *not* attributes: they name no colour, shape or size.
"""
from __future__ import annotations

from robot_assets import catalog

# spoken word -> canonical catalogue value (colour, shape or size)
SYNONYMS: dict[str, str] = {
    # size
    "little": "small",
    "tiny": "small",
    "big": "large",
    # shape
    "round": "cylinder",
    "circle": "cylinder",
    "square": "cube",
    "long": "brick",
    "rectangle": "brick",
}

# Words that point into space rather than describe the object (the paper's
# "deictic" speech events).
DEICTIC_WORDS: tuple[str, ...] = ("this", "that", "here", "there")

# canonical value -> attribute kind
ATTRIBUTE_KIND: dict[str, str] = {
    **{c: "colour" for c in catalog.COLOURS},
    **{s: "shape" for s in catalog.SHAPES},
    **{z: "size" for z in catalog.SIZES},
}


def canonical(word: str) -> str:
    """The canonical attribute value a spoken word names, or '' if none."""
    if word in ATTRIBUTE_KIND:
        return word
    return SYNONYMS.get(word, "")


def spellings(value: str) -> tuple[str, ...]:
    """Every spoken word for a canonical value: itself first, then its synonyms."""
    if value not in ATTRIBUTE_KIND:
        raise ValueError(f"{value!r} is not a catalogue colour, shape or size")
    return (value,) + tuple(w for w, v in SYNONYMS.items() if v == value)


def _check() -> None:
    for word, value in SYNONYMS.items():
        if value not in ATTRIBUTE_KIND:
            raise ValueError(f"synonym {word!r} maps to {value!r}, not a catalogue value")
        if word in ATTRIBUTE_KIND or word in DEICTIC_WORDS:
            raise ValueError(f"synonym {word!r} collides with a canonical or deictic word")


_check()
