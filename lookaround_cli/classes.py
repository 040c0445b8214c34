"""Task class space (DESIGN.md "Conventions"): index 0 is background, then the task classes."""

from __future__ import annotations

from pathlib import Path

#: The paper's six task classes (COCO category names), in label order 1..6.
DEFAULT_TASK_CLASSES: tuple[str, ...] = ("couch", "potted plant", "bed", "toilet", "tv", "dining table")

BACKGROUND = "__background__"


def coco_categories(classes: tuple[str, ...] | list[str] = DEFAULT_TASK_CLASSES) -> list[dict]:
    """COCO ``categories`` entries: ids 1..K in class order."""
    return [{"id": i + 1, "name": n, "supercategory": "object"} for i, n in enumerate(classes)]


def read_class_file(path: Path | str) -> tuple[str, ...]:
    """Class names from a file, in label order 1..K.

    Accepted: plain text (one name per line, ``#`` comments, blank lines skipped; an optional
    leading integer id per line, ``3 dining table``, is dropped), a JSON list of names, a JSON
    object with ``names`` (list, or ``{id: name}``) or COCO ``categories`` (sorted by id), and an
    Ultralytics dataset YAML (``names:`` as a list or ``{index: name}`` mapping).

    Raises:
        InputError: unreadable file, or no names in it.
    """
    import json

    from lookaround_cli.errors import InputError

    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise InputError(f"{p}: cannot read the class list ({e.strerror})") from None
    names: list[str] = []
    suffix = p.suffix.lower()
    if suffix in (".json", ".yaml", ".yml"):
        import yaml

        try:
            doc = json.loads(text) if suffix == ".json" else yaml.safe_load(text)
        except (ValueError, yaml.YAMLError) as e:  # json.JSONDecodeError is a ValueError
            raise InputError(f"{p}: not valid {suffix[1:].upper()} ({str(e).splitlines()[0]})") from None
        if isinstance(doc, dict) and "categories" in doc:
            cats = sorted(doc["categories"], key=lambda c: int(c["id"]))
            names = [str(c["name"]) for c in cats]
        elif isinstance(doc, dict) and "names" in doc:
            doc = doc["names"]
        if not names and isinstance(doc, dict):
            names = [str(doc[k]) for k in sorted(doc, key=lambda k: int(k))]
        elif not names and isinstance(doc, list):
            names = [str(n) for n in doc]
    else:
        for line in text.splitlines():
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            head, _, rest = line.partition(" ")
            names.append(rest.strip() if head.isdigit() and rest.strip() else line)
    names = [n.strip() for n in names if n.strip()]
    if not names:
        raise InputError(f"{p}: no class names found (one name per line, a JSON list, COCO categories or a YAML 'names:')")
    return tuple(names)


def parse_class_list(text: str | None) -> tuple[str, ...] | None:
    """Class names given on the command line: ``"chair,table,lamp"``, or the path of a file
    (:func:`read_class_file`). None or an empty list gives None.

    Raises:
        InputError: a repeated name, or an unreadable file.
    """
    from lookaround_cli.errors import InputError

    if text is None:
        return None
    if Path(text).is_file():
        names = read_class_file(text)
    else:
        names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        return None
    norm = [" ".join(n.replace("_", " ").replace("-", " ").lower().split()) for n in names]
    dup = sorted({n for n in norm if norm.count(n) > 1})
    if dup:
        raise InputError(f"class list {text!r}: {', '.join(dup)} given twice")
    if any(n in ("background", BACKGROUND) for n in norm):
        raise InputError(f"class list {text!r}: leave out the background class (label 0 is background)")
    return names
