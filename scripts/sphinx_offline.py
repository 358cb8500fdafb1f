"""A small Sphinx extension of the racing_lib book: no script that names a CDN.

Jupyter Book 1 always loads `sphinx_thebe`, and sphinx-thebe adds to every page
an inline script naming thebe's URL on unpkg.com, plus `sphinx-thebe.js`,
even when the launch buttons are off (book/_config.yml: `launch_buttons:
thebe: false`). Thebe would only load when a "live code" button is pressed,
but the book is meant to work offline and name no CDN, so this extension takes
both scripts out again when thebe is off, together with the inert
`text/x-thebe-config` block (a Binder configuration) that sphinx-thebe puts on
every page with code cells. book/_config.yml loads it with
`sphinx: local_extensions: {sphinx_offline: ../scripts}`.
"""

from __future__ import annotations

from typing import Any


def _is_thebe(filename: Any, attributes: dict[str, Any]) -> bool:
    body = str(attributes.get("body", ""))
    return "THEBE_JS_URL" in body or str(filename or "").endswith("sphinx-thebe.js")


def _thebe_on(app) -> bool:
    options = app.config.html_theme_options or {}
    return bool(options.get("launch_buttons", {}).get("thebe")) or bool(
        (getattr(app.config, "thebe_config", None) or {}).get("always_load")
    )


def drop_thebe_scripts(app, env, docnames) -> None:
    if _thebe_on(app):
        return
    app.registry.js_files = [(f, a) for f, a in app.registry.js_files if not _is_thebe(f, a)]
    builder = app.builder
    if hasattr(builder, "_js_files"):
        builder._js_files = [
            js for js in builder._js_files if not _is_thebe(js.filename, js.attributes)
        ]


def drop_thebe_config(app, doctree, docname) -> None:
    if _thebe_on(app):
        return
    from docutils import nodes

    for node in list(doctree.findall(nodes.raw)):
        if "text/x-thebe-config" in node.astext():
            node.parent.remove(node)


def setup(app) -> dict[str, Any]:
    # sphinx-thebe adds its scripts in env-before-read-docs at the default
    # priority (500); run after it.
    app.connect("env-before-read-docs", drop_thebe_scripts, priority=900)
    app.connect("doctree-resolved", drop_thebe_config, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True, "version": "1"}
