"""How the book shows a notebook's code cells: what is folded, and what fits the column.

A reader of a chapter page comes for the prose, the maths, the figures and the tables. The
code stays on the page (every number is computed there) but out of the way:

* the papermill ``parameters`` cell and a cell that only imports (and sets up the page's
  claims) are folded: MyST-NB's ``hide-input`` shows their source behind a "Show code cell
  source" toggle;
* the parameters' check cell (:data:`booktools.params.CHECK_TAG`) and a cell that only does
  the ledger's and the prose's bookkeeping (``claims.judge``, ``claims.not_testable``,
  ``claims.export``, ``glue``) show nothing: ``remove-input`` (their outputs, if any, would
  still show; these cells are written to have none);
* papermill's injected ``# Parameters`` cell (tag ``injected-parameters``) is removed from the
  HTML in the executed copy the build renders (:func:`hide_injected_parameters`).

:func:`fold_tag` decides a cell's tag from its source and tags alone; :func:`sync_folds` writes
the tags into the committed notebooks (``python -m booktools.cells``), and the tests fail when a
notebook's tags are not what the rule says. The tags only change the HTML: the downloaded
notebooks (:mod:`booktools.teaching`) keep every cell and every line.

A cell that mixes bookkeeping statements with code a reader should see is split
(:func:`mixed_bookkeeping` finds them, :func:`split_bookkeeping` splits one without changing
what it computes), so that the bookkeeping can be hidden on its own.

Widths: a code line longer than :data:`CODE_WIDTH` characters, or a printed line longer than
:data:`OUTPUT_WIDTH`, scrolls sideways in the content column of the book's theme at 1280 px
(measured in Chromium: 77 characters of the 14 px monospace font fit in a code cell's ``pre``,
75 in an output's). :func:`long_code_lines` and :func:`wide_outputs` find them;
:func:`wrap_source` rewraps a cell's long lines inside its brackets without changing its syntax
tree, and the build wraps printed sentences in the executed copy (:func:`wrap_printed_outputs`).
"""

from __future__ import annotations

import ast
import io
import json
import keyword
import re
import tokenize
from pathlib import Path

__all__ = ["CODE_WIDTH", "OUTPUT_WIDTH", "FOLD_TAGS", "HIDE", "REMOVE_INPUT", "REMOVE_CELL", "INJECTED_TAG",
           "statement_kind", "fold_tag", "in_solution", "mixed_bookkeeping", "split_bookkeeping", "sync_folds",
           "hide_injected_parameters", "long_code_lines", "logical_lines", "wide_outputs", "wrap_printed_line",
           "wrap_printed_outputs", "stray_displays", "displays_last_value", "wrap_source"]

CODE_WIDTH = 76
"""The longest code line (characters) that fits a code cell at 1280 px without scrolling."""
OUTPUT_WIDTH = 74
"""The longest printed line (characters) that fits an output block at 1280 px without scrolling."""

HIDE, REMOVE_INPUT, REMOVE_CELL = "hide-input", "remove-input", "remove-cell"
FOLD_TAGS = (HIDE, REMOVE_INPUT, REMOVE_CELL)
"""The MyST-NB tags this module decides; a cell carries at most one of them."""
INJECTED_TAG = "injected-parameters"
TEACHER_ONLY = "teacher-only"   # booktools.teaching.TEACHER_ONLY_TAG (the claims section)

# calls whose only use is the ledger (booktools.ledger.ClaimsPage) or the prose's glued numbers
_CLAIM_METHODS = {"judge", "not_testable", "export"}
_SETUP_CLASSES = {"ClaimsPage"}
_SOLUTION_START = re.compile(r"```\{solution-start\}")
_SOLUTION_END = re.compile(r"```\{solution-end\}")
# the repr of an object a cell displays by accident (its last line returns it)
_STRAY = re.compile(r"^(Verdict\(|Finding\(|PosixPath\(|WindowsPath\(|\[None(, None)*\]$|<matplotlib\.|"
                    r"\[<matplotlib\.|Text\(|FigureRecord\(|<Figure size)")


def _source(cell):
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def _tags(cell):
    return list(cell.get("metadata", {}).get("tags", []))


def _is_bookkeeping_call(node):
    if not isinstance(node, ast.Call):
        return False
    func = node.func
    if isinstance(func, ast.Name):
        return func.id == "glue" or func.id in _SETUP_CLASSES
    return (isinstance(func, ast.Attribute) and func.attr in _CLAIM_METHODS
            and isinstance(func.value, ast.Name) and func.value.id == "claims")


def statement_kind(node):
    """``"import"``, ``"bookkeeping"`` or ``"code"``: what a top-level statement of a cell does.

    Bookkeeping is a call of ``glue``, of ``claims.judge``/``not_testable``/``export`` or of
    ``ClaimsPage``, bare or assigned to names, or a ``for`` loop whose body is only that.
    """
    if isinstance(node, ast.Import | ast.ImportFrom):
        return "import"
    if isinstance(node, ast.Expr | ast.Assign | ast.AnnAssign) and _is_bookkeeping_call(node.value):
        return "bookkeeping"
    if isinstance(node, ast.For) and not node.orelse and all(statement_kind(s) == "bookkeeping" for s in node.body):
        return "bookkeeping"
    return "code"


def _statements(source):
    try:
        return ast.parse(source).body
    except SyntaxError:
        return None


def fold_tag(cell):
    """The one fold tag (:data:`FOLD_TAGS`) cell ``cell`` must carry in the book, or None.

    ``hide-input`` for the parameters cell and a cell of imports (with, at most, the page's
    claims set up); ``remove-cell`` for papermill's injected parameters; ``remove-input`` for
    the parameters' check cell and a cell of bookkeeping only (:func:`statement_kind`), with
    perhaps the imports it needs; None for the rest, markdown cells included.
    """
    if cell.get("cell_type") != "code":
        return None
    tags = _tags(cell)
    if INJECTED_TAG in tags:
        return REMOVE_CELL
    if "parameters" in tags:
        return HIDE
    if "parameters-check" in tags:   # the check of the parameters shown just above: no output, nothing to read
        return REMOVE_INPUT
    body = _statements(_source(cell))
    if not body:
        return None
    kinds = {statement_kind(s) for s in body}
    if kinds == {"bookkeeping"} or (kinds == {"import", "bookkeeping"} and not all(
            _is_setup(s) for s in body if statement_kind(s) == "bookkeeping")):
        return REMOVE_INPUT
    if "import" in kinds and kinds <= {"import", "bookkeeping"}:
        return HIDE
    return None


def in_solution(cells):
    """For each cell of ``cells``, whether it lies inside an exercise's solution (between the markers)."""
    inside, out = False, []
    for cell in cells:
        out.append(inside and cell.get("cell_type") == "code")
        text = _source(cell) if cell.get("cell_type") == "markdown" else ""
        marks = sorted([(m.start(), True) for m in _SOLUTION_START.finditer(text)]
                       + [(m.start(), False) for m in _SOLUTION_END.finditer(text)])
        if marks:
            inside = marks[-1][1]   # the cell's last marker decides what follows it
    return out


def mixed_bookkeeping(nb):
    """Cells of ``nb`` outside the solutions that mix bookkeeping with code: ``[(cell index, [lines])]``.

    ``lines`` are the first lines (from 1) of the bookkeeping statements (the page's claims
    set up does not count); such a cell should be split so that its bookkeeping can be
    folded on its own. The solutions are left alone (they are folded whole, and their answer
    cells are what the grader checks), and so is the teacher's claims section.
    """
    found = []
    for i, (cell, solution) in enumerate(zip(nb["cells"], in_solution(nb["cells"]))):
        if (cell.get("cell_type") != "code" or solution or fold_tag(cell) is not None
                or TEACHER_ONLY in _tags(cell)):
            continue
        body = _statements(_source(cell)) or []
        kinds = [statement_kind(s) for s in body]
        lines = [s.lineno for s, k in zip(body, kinds) if k == "bookkeeping" and not _is_setup(s)]
        if lines and "code" in kinds:
            found.append((i, lines))
    return found


def _with_tag(cell, tag):
    """Whether ``cell``'s fold tags already equal ``tag``; sets them when not."""
    tags = _tags(cell)
    want = [t for t in tags if t not in FOLD_TAGS] + ([tag] if tag else [])
    if tags == want:
        return True
    if want:
        cell.setdefault("metadata", {})["tags"] = want
    else:
        cell.get("metadata", {}).pop("tags", None)
    return False


def sync_folds(notebook_paths, check=False):
    """Give every cell of each notebook the fold tag of :func:`fold_tag`; returns the paths that were out of date.

    With ``check`` nothing is written. A fold tag the rule does not give is removed, so the
    rule alone decides what the pages fold.
    """
    stale = []
    for path in map(Path, notebook_paths):
        nb = json.loads(path.read_text(encoding="utf-8"))
        same = [_with_tag(cell, fold_tag(cell)) for cell in nb["cells"]]
        if all(same):
            continue
        stale.append(path)
        if not check:
            path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return stale


def hide_injected_parameters(path):
    """Tag papermill's injected parameters cell of executed notebook ``path`` ``remove-cell``; how many were tagged.

    The build calls it on the executed copy before jupyter-book renders it; the committed
    notebooks and the downloads never have that cell.
    """
    path = Path(path)
    nb = json.loads(path.read_text(encoding="utf-8"))
    count = 0
    for cell in nb["cells"]:
        tags = _tags(cell)
        if INJECTED_TAG in tags and REMOVE_CELL not in tags:
            cell.setdefault("metadata", {})["tags"] = tags + [REMOVE_CELL]
            count += 1
    if count:
        path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return count


def long_code_lines(nb, width=CODE_WIDTH):
    """The code lines a page shows longer than ``width``: ``[(cell index, line number from 1, length)]``.

    Cells whose code the page does not show (``remove-input``, ``remove-cell``) do not count,
    nor do the lines of import statements (their layout is ruff's isort's, at the project's
    line length; they sit in folded cells).
    """
    found = []
    for i, cell in enumerate(nb["cells"]):
        if cell.get("cell_type") != "code" or {REMOVE_INPUT, REMOVE_CELL} & set(_tags(cell)):
            continue
        source = _source(cell)
        imports = set()
        for node in _statements(source) or []:
            if isinstance(node, ast.Import | ast.ImportFrom):
                imports.update(range(node.lineno, node.end_lineno + 1))
        found += [(i, n, len(line)) for n, line in enumerate(source.splitlines(), 1)
                  if len(line) > width and n not in imports]
    return found


def logical_lines(source):
    """How many logical lines (statements' lines, not their continuations) ``source`` has."""
    try:
        return sum(tok.type == tokenize.NEWLINE for tok in _tokens(source))
    except (tokenize.TokenError, IndentationError, SyntaxError):
        return len(source.splitlines())


def _shown(cell):
    tags = _tags(cell)
    return REMOVE_CELL not in tags and "remove-output" not in tags


def wide_outputs(nb, width=OUTPUT_WIDTH):
    """Printed lines of executed ``nb`` that scroll sideways: ``[(cell index, length, the line's start)]``.

    Looks at the stream outputs and the plain-text results a page shows (not those of
    removed cells or outputs); Markdown, HTML and images wrap or scale, so they do not count.
    """
    found = []
    for i, cell in enumerate(nb["cells"]):
        if cell.get("cell_type") != "code" or not _shown(cell):
            continue
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                text = out.get("text", "")
            elif out.get("output_type") in ("execute_result", "display_data"):
                data = out.get("data", {})
                if any(k != "text/plain" for k in data):
                    continue
                text = data.get("text/plain", "")
            else:
                continue
            text = "".join(text) if isinstance(text, list) else text
            found += [(i, len(line), line[:40]) for line in text.splitlines() if len(line) > width]
    return found


_ALIGNED = re.compile(r"\S(  +|\t)\S")   # a run of spaces between words: columns lined up, not a sentence


def wrap_printed_line(line, width=OUTPUT_WIDTH):
    """``line`` of printed text cut into lines of at most ``width`` characters at spaces, or None.

    The continuation lines are indented two spaces more than the line. A line whose words are
    lined up in columns (two spaces or a tab between them) is a table, not a sentence: None, as
    for a line that fits or has no space to cut at.
    """
    import textwrap

    lead = line[:len(line) - len(line.lstrip())]
    if len(line) <= width or _ALIGNED.search(line.strip()) or " " not in line.strip():
        return None
    lines = textwrap.wrap(line.strip(), width, initial_indent=lead, subsequent_indent=lead + "  ",
                          break_long_words=False, break_on_hyphens=False)
    return "\n".join(lines) if len(lines) > 1 else None


def wrap_printed_outputs(path, width=OUTPUT_WIDTH):
    """Wrap the long sentences executed notebook ``path`` printed (stdout) to ``width``; how many lines were wrapped.

    The build calls it on the executed copy before jupyter-book renders it, so that no printed
    sentence scrolls sideways; every character printed stays (only spaces become line breaks).
    Lined-up tables are left as they are (:func:`wide_outputs` still finds them). The committed
    notebooks and their downloads are not touched.
    """
    path = Path(path)
    nb = json.loads(path.read_text(encoding="utf-8"))
    count = 0
    for cell in nb["cells"]:
        for out in cell.get("outputs", []) if cell.get("cell_type") == "code" else []:
            if out.get("output_type") != "stream" or out.get("name") != "stdout":
                continue
            text = "".join(out["text"]) if isinstance(out["text"], list) else out["text"]
            lines = []
            for line in text.split("\n"):
                wrapped = wrap_printed_line(line, width)
                count += wrapped is not None
                lines.append(line if wrapped is None else wrapped)
            out["text"] = "\n".join(lines)
    if count:
        path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return count


def stray_displays(nb):
    """Results an executed ``nb`` displays by accident (a Verdict, a path, a list of None, a matplotlib object).

    ``[(cell index, the repr's start)]``: the cell's last line returns an object whose repr
    IPython shows; end that line with ``;`` or assign it.
    """
    found = []
    for i, cell in enumerate(nb["cells"]):
        for out in cell.get("outputs", []) if cell.get("cell_type") == "code" else []:
            if out.get("output_type") != "execute_result":
                continue
            text = out.get("data", {}).get("text/plain", "")
            text = "".join(text) if isinstance(text, list) else text
            if _STRAY.match(text.strip()):
                found.append((i, text.strip()[:60]))
    return found


# calls whose returned value IPython would show by accident: the ledger's, a figure's record, matplotlib's artists
_FIGURE_CALLS = {"show_figure"}
_ARTIST_OWNERS = {"plt", "ax", "axes", "fig"}


def _displays_by_accident(call):
    func = call.func
    if isinstance(func, ast.Name):
        return func.id in _FIGURE_CALLS
    if isinstance(func, ast.Attribute) and isinstance(func.value, ast.Name):
        return (func.value.id == "claims" and func.attr in _CLAIM_METHODS) or func.value.id in _ARTIST_OWNERS
    return False


def displays_last_value(source):
    """Whether a cell of ``source`` ends with a call whose value IPython would display by accident.

    True when the last statement is a call of ``claims.judge``/``not_testable``/``export`` (a
    Verdict, a path), of ``show_figure`` (its record) or of a method of ``plt``, ``ax``,
    ``axes`` or ``fig`` (an artist), not followed by ``;``.
    """
    body = _statements(source)
    if not body or not isinstance(body[-1], ast.Expr) or not isinstance(body[-1].value, ast.Call):
        return False
    if not _displays_by_accident(body[-1].value):
        return False
    skip = (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.ENDMARKER, tokenize.INDENT, tokenize.DEDENT)
    last = [tok for tok in _tokens(source) if tok.type not in skip][-1]
    return last.string != ";"


# -- rewrapping ---------------------------------------------------------------------------------------------------

_OPEN, _CLOSE = "([{", ")]}"
_BREAK_BEFORE = {"+", "-", "*", "/", "//", "@", "%", "and", "or", "if", "else", "for", "|", "&"}


def _tokens(source):
    return list(tokenize.generate_tokens(io.StringIO(source).readline))


def _breaks(source, row, width=CODE_WIDTH):
    """Candidate breaks on line ``row`` (from 1): ``[(column, indent, depth, opener)]``, the best first.

    After a comma and before a binary operator or a comprehension's ``for``, inside brackets
    (not inside a subscript); the continuation lines up with the first character after the
    innermost open bracket. When that is deeper than half the width, the break may go right
    after the bracket, the continuation indented by four (``opener`` is then the bracket's
    position, else None). Breaks at the outermost bracket come first, then the later ones.
    """
    stack, found, prev, logical = [], [], None, 0
    toks = _tokens(source)
    for k, tok in enumerate(toks):
        if tok.start[0] > row:
            break
        on_row = tok.start[0] == row
        if not stack and (prev is None or prev.type in (tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT)):
            logical = tok.start[1]   # the indent of the statement this token starts
        if stack and stack[-1][1] is None and tok.type not in (tokenize.NL, tokenize.COMMENT):
            stack[-1][1] = tok.start[1]   # where the bracket's contents start: its visual indent
        if tok.type == tokenize.OP and tok.string in _OPEN:
            subscript = tok.string == "[" and prev is not None and (
                (prev.type == tokenize.NAME and not keyword.iskeyword(prev.string))
                or prev.string in (")", "]") or prev.type == tokenize.STRING)
            hanging = logical + 4 * (len(stack) + 1)
            subscript = subscript or any(b[2] for b in stack)   # nothing breaks inside a subscript
            stack.append([tok.start, None, subscript])
            nxt = toks[k + 1] if k + 1 < len(toks) else None
            if (on_row and not subscript and nxt is not None and nxt.start[0] == row and nxt.string not in _CLOSE
                    and nxt.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.COMMENT)
                    and tok.start[1] + 1 > width // 2 and hanging < tok.start[1] + 1):
                found.append((nxt.start[1], hanging, len(stack), tok.start))
        elif tok.type == tokenize.OP and tok.string in _CLOSE:
            if stack:
                stack.pop()
        elif stack and on_row and not any(b[2] for b in stack):
            nxt = toks[k + 1] if k + 1 < len(toks) else None
            indent = stack[-1][1] if stack[-1][1] is not None else stack[-1][0][1] + 1
            if (tok.type == tokenize.OP and tok.string == "," and nxt is not None and nxt.start[0] == row
                    and nxt.type not in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE)
                    and nxt.string not in _CLOSE):
                found.append((nxt.start[1], indent, len(stack), None))
            elif (tok.string in _BREAK_BEFORE and prev is not None and prev.start[0] == row
                  and (prev.type in (tokenize.NAME, tokenize.NUMBER, tokenize.STRING) or prev.string in _CLOSE)
                  and prev.string not in ("lambda", "not", "in", "is", "else", "if", "and", "or", "for")
                  and tok.type in (tokenize.OP, tokenize.NAME)):
                found.append((tok.start[1], indent, len(stack), None))
        if tok.type not in (tokenize.NL, tokenize.COMMENT):
            prev = tok
    text = source.split("\n")[row - 1]
    found = [c for c in found if text[:c[0]].strip() and text[c[0]:].strip() and c[1] < c[0]]
    visual = sorted((c for c in found if c[3] is None and c[1] <= width // 2), key=lambda c: (c[2], -c[0]))
    rest = sorted((c for c in found if not (c[3] is None and c[1] <= width // 2)),
                  key=lambda c: (c[3] is None, c[2], -c[0]))   # a hanging break before a deep visual one
    return visual + rest


def _rows_inside(source, row, col):
    """The later lines whose first token sits inside a bracket opened on line ``row`` at column ``col`` or after."""
    stack, seen, out = [], set(), []
    for tok in _tokens(source):
        if tok.type in (tokenize.NL, tokenize.NEWLINE, tokenize.COMMENT, tokenize.INDENT, tokenize.DEDENT):
            continue
        if tok.start[0] > row and tok.start[0] not in seen:
            seen.add(tok.start[0])
            if not stack:
                break
            if stack[-1][0] == row and stack[-1][1] >= col:
                out.append(tok.start[0])
        if tok.type == tokenize.OP and tok.string in _OPEN:
            stack.append(tok.start)
        elif tok.type == tokenize.OP and tok.string in _CLOSE and stack:
            stack.pop()
    return out


def _closing_row(source, opener):
    """The line (from 1) of the bracket that closes the one opened at ``opener`` (row, column)."""
    depth = None
    for tok in _tokens(source):
        if tok.type != tokenize.OP:
            continue
        if tok.start == opener:
            depth = 0
        if depth is None:
            continue
        depth += (tok.string in _OPEN) - (tok.string in _CLOSE)
        if depth == 0:
            return tok.start[0]
    return opener[0]


def _parenthesized(line, source, row):
    """``line`` (a whole statement at depth 0) with its import list or assigned value in parentheses, or None."""
    body = _statements(line.strip())
    if not body or len(body) != 1 or body[0].lineno != body[0].end_lineno:
        return None
    node, lead = body[0], len(line) - len(line.lstrip())
    if isinstance(node, ast.ImportFrom) and " import " in line and "(" not in line:
        head, names = line.split(" import ", 1)
        return f"{head} import ({names.strip()})"
    if isinstance(node, ast.Assign | ast.AugAssign | ast.AnnAssign) and node.value is not None:
        start = lead + node.value.col_offset
        value = line[start:].rstrip()
        if value.startswith("(") and value.endswith(")"):
            return None
        return f"{line[:start]}({value})"
    return None


def _split_string(line, row, source, width):
    """``line`` with its string literal that crosses ``width`` split in two adjacent literals, or None."""
    stack = 0
    for tok in _tokens(source):
        if tok.start[0] > row:
            break
        if tok.type == tokenize.OP and tok.string in _OPEN:
            stack += 1
        elif tok.type == tokenize.OP and tok.string in _CLOSE:
            stack -= 1
        elif (tok.type == tokenize.STRING and tok.start[0] == row == tok.end[0] and stack > 0
              and tok.end[1] > width):
            m = re.match(r"(?i)([rfu]{0,2})(['\"])", tok.string)
            if not m or tok.string.startswith(m.group(0) * 3) or "b" in m.group(1).lower():
                continue
            prefix, quote = m.group(1), m.group(2)
            body = tok.string[len(prefix) + 1:-1]
            depth, cut = 0, None
            for j, ch in enumerate(body):
                if "f" in prefix.lower():
                    depth += (ch == "{") - (ch == "}")
                col = tok.start[1] + len(prefix) + 1 + j
                if ch == " " and depth == 0 and col + 2 <= width and j > 0 and not body[:j + 1].endswith("\\ "):
                    cut = j + 1
            if cut is None or cut >= len(body):
                continue
            first, second = body[:cut], body[cut:]
            new = f"{prefix}{quote}{first}{quote}", f"{prefix}{quote}{second}{quote}"
            indent = tok.start[1]
            return line[:tok.start[1]] + new[0] + "\n" + " " * indent + new[1] + line[tok.end[1]:]
    return None


def _same_tree(a, b):
    try:
        return ast.dump(ast.parse(a)) == ast.dump(ast.parse(b))
    except SyntaxError:
        return False


def _wrap_comment(line, width):
    """A comment line longer than ``width`` as two comment lines, cut at a space; None when it cannot be."""
    lead = len(line) - len(line.lstrip())
    text = line.strip()
    if not text.startswith("#") or len(text) < 3:
        return None
    cut = line.rfind(" ", lead + 2, width + 1)
    if cut <= lead + 2 or not line[cut:].strip():
        return None
    return line[:cut].rstrip() + "\n" + " " * lead + "# " + line[cut:].strip()


def wrap_source(source, width=CODE_WIDTH):
    """``source`` with its lines longer than ``width`` rewrapped; its syntax tree unchanged.

    A long line is broken inside its brackets after a comma (or before a binary operator),
    its continuation lined up under the first character after the open bracket; a string
    literal that still crosses the width is split at a space into two adjacent literals
    (Python joins them back); a trailing comment goes to its own line above. Each change is
    kept only when the source parses to the same tree. Lines it cannot shorten stay as they are.
    """
    if _statements(source) is None:
        return source
    lines = source.split("\n")
    row, guard = 1, 0
    while row <= len(lines) and guard < 10_000:
        guard += 1
        line = lines[row - 1]
        if len(line) <= width:
            row += 1
            continue
        text, saved = "\n".join(lines), list(lines)
        new = _wrap_comment(line, width) if line.lstrip().startswith("#") else None
        comment = _comment_start(text, row)
        if new is None and comment is not None and line[:comment].strip():   # a trailing comment goes above first
            lead = len(line) - len(line.lstrip())
            new = " " * lead + line[comment:].rstrip() + "\n" + line[:comment].rstrip()
        breaks = _breaks(text, row, width)
        fits = [c for c in breaks if len(line[:c[0]].rstrip()) <= width]
        if fits and new is None:
            col, ind, _depth, opener = fits[0]
            new = line[:col].rstrip() + "\n" + " " * ind + line[col:].lstrip()
            shift = col - len(line[col:]) + len(line[col:].lstrip()) - ind
            if opener is not None:   # the lines after, inside that bracket, move left with it
                end = _closing_row(text, opener)
                for r in range(row + 1, end + 1):
                    old = lines[r - 1]
                    lines[r - 1] = old[min(shift, len(old) - len(old.lstrip())):]
            else:   # the lines aligned inside brackets that open on the part moved, move with it
                for r in _rows_inside(text, row, col):
                    old = lines[r - 1]
                    lines[r - 1] = old[min(shift, len(old) - len(old.lstrip())):] if shift > 0 else " " * -shift + old
        if new is None:
            new = _split_string(line, row, text, width)
        if new is None:
            comment = _comment_start(text, row)
            if comment is not None and line[:comment].strip():
                lead = len(line) - len(line.lstrip())
                new = " " * lead + line[comment:].rstrip() + "\n" + line[:comment].rstrip()
        if new is None and len(lines) >= row and _depth_zero_line(text, row):
            new = _parenthesized(line, text, row)
        if new is None:
            short = [c for c in breaks if c[3] is None]
            if short:   # the first break, even if its head is still long: the rest may fit
                col, ind = min(short)[:2]
                new = line[:col].rstrip() + "\n" + " " * ind + line[col:].lstrip()
        candidate = "\n".join(lines[:row - 1] + [new] + lines[row:]) if new is not None else None
        if candidate is None or not _same_tree(source, candidate):
            lines = saved
            row += 1
            continue
        lines = candidate.split("\n")
    return "\n".join(lines)


def _depth_zero_line(source, row):
    """Whether line ``row`` of ``source`` is one whole logical line (it starts and ends at bracket depth 0)."""
    depth, start_depth = 0, None
    for tok in _tokens(source):
        if tok.start[0] == row and start_depth is None:
            start_depth = depth
        if tok.start[0] > row:
            break
        if tok.type == tokenize.OP:
            depth += (tok.string in _OPEN) - (tok.string in _CLOSE)
    return start_depth == 0 and depth == 0


def _comment_start(source, row):
    for tok in _tokens(source):
        if tok.start[0] == row and tok.type == tokenize.COMMENT:
            return tok.start[1]
        if tok.start[0] > row:
            break
    return None


# -- splitting the bookkeeping out of a cell -------------------------------------------------------------------------

def _names(node):
    """(names it reads, names it binds, names whose objects it may change in place) of statement ``node``."""
    loads, stores, changes = set(), set(), set()
    for sub in ast.walk(node):
        if isinstance(sub, ast.alias):
            stores.add(sub.asname or sub.name.split(".")[0])
        elif isinstance(sub, ast.Name):
            (loads if isinstance(sub.ctx, ast.Load) else stores).add(sub.id)
        elif isinstance(sub, ast.Attribute | ast.Subscript) and isinstance(sub.ctx, ast.Store | ast.Del):
            base = sub.value
            while isinstance(base, ast.Attribute | ast.Subscript):
                base = base.value
            if isinstance(base, ast.Name):
                changes.add(base.id)
        elif isinstance(sub, ast.Call) and isinstance(sub.func, ast.Attribute):
            base = sub.func.value
            while isinstance(base, ast.Attribute | ast.Subscript):
                base = base.value
            if isinstance(base, ast.Name):
                changes.add(base.id)   # a method may change its object (rows.append)
    return loads, stores, changes


def _can_follow(later, earlier):
    """Whether statement ``earlier`` may run after statement ``later`` instead of before it."""
    l1, s1, c1 = _names(earlier)
    l2, s2, c2 = _names(later)
    return not (s1 & (l2 | s2) or l1 & (s2 | c2) or c1 & (l2 | s2 | c2))


def _quiet(text, node):
    """``text`` of statement ``node`` ending with ``;`` when it is an expression IPython would display."""
    if displays_last_value(text) and text.rstrip()[-1:] != ";":
        if "#" in text.splitlines()[-1]:
            return text   # a trailing comment: leave it (the caller's check refuses the split)
        return text.rstrip() + ";"
    return text


def split_bookkeeping(source):
    """``source`` as a list of cell sources: its code first, its bookkeeping (:func:`statement_kind`) apart.

    A bookkeeping statement moves to the end of the cell when nothing the later code does
    depends on it, or changes what it reads (names read, bound, or whose objects a method
    call may change); otherwise the cell is cut there. Statements run in an order that
    computes the same values, and a part whose last statement would now be displayed ends
    with ``;``. A cell with nothing to split comes back as ``[source]``.
    """
    body = _statements(source)
    if not body:
        return [source]
    lines = source.split("\n")
    starts = [0] + [s.end_lineno for s in body[:-1]]   # each statement takes the comments before it
    pieces = ["\n".join(lines[a:s.end_lineno]).strip("\n") for a, s in zip(starts, body)]
    tail = "\n".join(lines[body[-1].end_lineno:]).strip()
    if tail:
        pieces[-1] += "\n" + tail
    kinds = [statement_kind(s) for s in body]
    if "import" in kinds and "code" in kinds:
        return _split_imports(body, kinds, pieces, source)
    if "bookkeeping" not in kinds or "code" not in kinds or "import" in kinds:
        return [source]
    # each bookkeeping statement is pushed later, past every code statement it may follow
    order = list(range(len(body)))
    for i in reversed(range(len(body))):
        if kinds[i] != "bookkeeping":
            continue
        pos = order.index(i)
        while pos + 1 < len(order) and kinds[order[pos + 1]] == "code" and _can_follow(body[order[pos + 1]], body[i]):
            order[pos], order[pos + 1] = order[pos + 1], order[pos]
            pos += 1
    # then each one joins the bookkeeping before it when it may run before the code in between
    for i in [j for j in order if kinds[j] == "bookkeeping"]:
        pos = order.index(i)
        back = pos
        while back > 0 and kinds[order[back - 1]] == "code" and _can_follow(body[i], body[order[back - 1]]):
            back -= 1
        if back < pos and back > 0 and kinds[order[back - 1]] == "bookkeeping":
            order.insert(back, order.pop(pos))
    groups = []
    for i in order:
        kind = "bookkeeping" if kinds[i] == "bookkeeping" else "code"
        if groups and groups[-1][0] == kind:
            groups[-1][1].append(i)
        else:
            groups.append((kind, [i]))
    parts = []
    for _kind, idx in groups:
        text = "\n".join(pieces[i] for i in idx)
        parts.append(_quiet(text, body[idx[-1]]))
    return parts


def _is_setup(node):
    return (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) and isinstance(node.value.func, ast.Name)
            and node.value.func.id in _SETUP_CLASSES)


def _split_imports(body, kinds, pieces, source):
    """The imports (and the page's claims set up) of a cell that also computes, first and apart; then the rest split."""
    head = [i for i, k in enumerate(kinds) if k == "import" or _is_setup(body[i])]
    # a setup that needs what the code above it computes stays; every import must be able to go first
    head = [i for i in head if kinds[i] == "import" or all(_can_follow(body[i], body[j]) for j in range(i) if j not in head)]
    for i in head:   # each may run before every statement above it that is not moved too
        if not all(_can_follow(body[i], body[j]) for j in range(i) if j not in head):
            return [source]
    rest = [i for i in range(len(body)) if i not in head]
    first = "\n".join(pieces[i] for i in head)
    return [first] + split_bookkeeping("\n".join(pieces[i] for i in rest))


if __name__ == "__main__":
    import sys

    paths = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("*.ipynb"))
    out = sync_folds(paths, check="--check" in sys.argv)
    print("\n".join(f"{'out of date' if '--check' in sys.argv else 'updated'}: {p.name}" for p in out)
          or "fold tags up to date")
