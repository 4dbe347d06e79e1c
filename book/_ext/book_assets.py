"""Sphinx extension of this book: repeated inline scripts, and exercise numbers by chapter.

1. sphinx-thebe and sphinx-togglebutton register inline ``<script>`` bodies after the HTML
   builder has started, and Sphinx 7 then emits each of them twice: the two copies differ
   only in their file name (None in one, "" in the other), so Sphinx's own check for
   repeats misses them. The second ``const THEBE_JS_URL = ...`` is a JavaScript error in
   every page, which the browser test (``booktools.sitecheck``) reports. The first
   copy of each script is kept.
2. sphinx-exercise numbers exercises sequentially through the whole book, so the first
   exercise of Chapter 2 would read "Exercise 3". Every exercise of this book has a label
   ``ex-<chapter>-<n>``; its title, and every link to it that shows its number, are given
   the number ``<chapter>.<n>`` instead (the numbering the student and teacher notebooks
   of ``booktools.teaching`` use).
"""

import re

_TITLE = re.compile(r'(<div class="exercise[^"]*" id="ex-(\d+)-(\d+)">\s*<p class="admonition-title">'
                    r'<span class="caption-number">)Exercise \d+ ')
_LINK = re.compile(r'(<a class="reference internal" href="[^"]*#ex-(\d+)-(\d+)"[^>]*>\s*(?:<span[^>]*>)?\s*)Exercise \d+(?![.\d])')


def _drop_repeated_scripts(app, pagename, templatename, context, doctree):
    scripts = context.get("script_files")
    if not scripts:
        return
    seen, kept = set(), []
    for script in scripts:
        # the same inline body is registered once with filename None and once with ""
        filename = getattr(script, "filename", script) or ""
        key = (str(filename), tuple(sorted(getattr(script, "attributes", {}).items())))
        if key in seen:
            continue
        seen.add(key)
        kept.append(script)
    scripts[:] = kept  # in place: handlers that run later (MathJax) append to this list


def _number_exercises_by_chapter(app, pagename, templatename, context, doctree):
    body = context.get("body")
    if not body or "ex-" not in body:
        return
    body = _TITLE.sub(lambda m: f"{m.group(1)}Exercise {m.group(2)}.{m.group(3)} ", body)
    context["body"] = _LINK.sub(lambda m: f"{m.group(1)}Exercise {m.group(2)}.{m.group(3)}", body)


def setup(app):
    app.connect("html-page-context", _drop_repeated_scripts, priority=100)
    app.connect("html-page-context", _number_exercises_by_chapter)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
