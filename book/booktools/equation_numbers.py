"""The thesis's numbered equations, read off its text transcription into ``data/thesis_equation_numbers.json``.

The transcription (``maurelli-2022-learning-to-filtering.txt``, kept outside the repository in the
project's shared folder) prints every display equation on one line between ``$$`` signs. An
equation's number is a ``(c.n)`` or ``(c.na)`` at the end of a display or of a row of a
``cases``/``aligned`` display, in one of four styles::

    ... \\quad (3.10)$$        ... & (3.1a) \\\\ ...        ... \\tag{6.8a}$$        $$(3.28c)$$

A number inside a display anywhere else (``\\stackrel{(3.1a)}{=}``) is a reference, not a
label. :func:`extract` returns one record per number of Chapters 3-7, in the order of the text,
with the section it stands in and the display line exactly as transcribed; :func:`main` writes
the data file. Run it again when the transcription changes::

    python -m booktools.equation_numbers /path/to/maurelli-2022-learning-to-filtering.txt

The registry test (``tests/test_equation_registry.py``) reads only the data file.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

__all__ = ["CHAPTERS", "extract", "main"]

CHAPTERS = ("3", "4", "5", "6", "7")

_DISPLAY = re.compile(r"\$\$(.*?)\$\$")
# a number at the end of a display or of one of its rows (the rest is empty, a row break or \end{...})
_LABEL = re.compile(r"(?:\\quad\s*|&\s*|^\s*)\((\d)\.(\d+)([a-z]?)\)|\\tag\{(\d)\.(\d+)([a-z]?)\}")
_HEADING = re.compile(r"^(\d)\.(\d+)(?:\.(\d+))? [A-Z]")
_CHAPTER = re.compile(r"^CHAPTER (\d+)\s*$")


def _sort_key(number):
    c, n, letter = re.fullmatch(r"(\d)\.(\d+)([a-z]?)", number).groups()
    return int(c), int(n), letter


def extract(text):
    """Every numbered equation of Chapters 3-7 in ``text`` (the transcription), in the text's order.

    Parameters
    ----------
    text : str
        The thesis transcription.

    Returns
    -------
    list of dict
        ``{"number", "chapter", "section", "line", "latex"}``: ``line`` counts from 1, ``latex`` is
        the display between its ``$$`` signs, as transcribed (a display carrying several numbers
        appears once per number).

    Raises
    ------
    ValueError
        When a number is labelled twice, or the numbers of a chapter are out of order or skip one.

    Examples
    --------
    >>> text = "CHAPTER 3\\n3.1 Framework\\n$$x = 1 \\\\quad (3.1)$$\\n$$y \\\\stackrel{(3.1)}{=} 1 \\\\tag{3.2}$$"
    >>> [(e["number"], e["section"], e["line"]) for e in extract(text)]
    [('3.1', '3.1', 3), ('3.2', '3.1', 4)]
    """
    records, seen = [], {}
    chapter, section = None, None
    for lineno, line in enumerate(text.split("\n"), start=1):
        if m := _CHAPTER.match(line):
            chapter, section = m.group(1), m.group(1)
            continue
        if chapter and (m := _HEADING.match(line)) and m.group(1) == chapter:
            section = ".".join(g for g in m.groups() if g)
            continue
        for disp in _DISPLAY.finditer(line):
            body = disp.group(1)
            for lab in _LABEL.finditer(body):
                rest = body[lab.end():].strip()
                if rest and not (rest.startswith("\\\\") or rest.startswith("\\end")):
                    continue    # a reference inside the display, not its label
                g = lab.groups()
                c, n, letter = g[:3] if g[0] else g[3:]
                number = f"{c}.{n}{letter}"
                if c not in CHAPTERS:
                    continue
                if number in seen:
                    raise ValueError(f"equation ({number}) is labelled twice: lines {seen[number]} and {lineno}")
                if c != chapter:
                    raise ValueError(f"equation ({number}) on line {lineno} stands in chapter {chapter}")
                seen[number] = lineno
                records.append({"number": number, "chapter": int(c), "section": section, "line": lineno,
                                "latex": body})
    _check_sequence([r["number"] for r in records])
    return records


def _check_sequence(numbers):
    if numbers != sorted(numbers, key=_sort_key):
        raise ValueError("the equation numbers are not in the order of the text")
    for c in CHAPTERS:
        ints = sorted({_sort_key(n)[1] for n in numbers if n.startswith(c + ".")})
        missing = sorted(set(range(1, ints[-1] + 1)) - set(ints)) if ints else []
        if missing:
            raise ValueError(f"chapter {c} skips equation numbers {missing}")


def main(argv=None):
    """Write ``data/thesis_equation_numbers.json`` from the transcription named on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("transcription", type=Path)
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).resolve().parents[2] / "data" / "thesis_equation_numbers.json")
    args = parser.parse_args(argv)
    records = extract(args.transcription.read_text(encoding="utf-8"))
    counts = {c: sum(r["chapter"] == int(c) for r in records) for c in CHAPTERS}
    data = {
        "description": "Every numbered equation of Chapters 3-7 of the thesis, as the text transcription prints it: "
                       "number, chapter, section, line of the transcription, and the display (LaTeX between its $$ "
                       "signs, verbatim; a display with several numbered rows appears under each of its numbers). "
                       "Written by booktools.equation_numbers; data/equations/ch0N.json give each number's status.",
        "source": "Maurelli (2022), Chapters 3-7, display equations of the text transcription "
                  f"({args.transcription.name})",
        "counts": counts,
        "equations": records,
    }
    args.out.write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    print(f"{len(records)} equations ({', '.join(f'ch{c} {n}' for c, n in counts.items())}) -> {args.out}")


if __name__ == "__main__":
    main()
