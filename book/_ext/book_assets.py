"""Sphinx extension of this book: drop repeated inline scripts from every page.

sphinx-thebe and sphinx-togglebutton register inline ``<script>`` bodies after the HTML
builder has started, and Sphinx 7 then emits each of them twice: the two copies differ
only in their file name (None in one, "" in the other), so Sphinx's own check for repeats
misses them. The second ``const THEBE_JS_URL = ...`` is a JavaScript error in every page,
which the browser test (``ddfilter_lite.sitecheck``) reports. This extension keeps the
first copy of each script.
"""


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


def setup(app):
    app.connect("html-page-context", _drop_repeated_scripts, priority=100)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
