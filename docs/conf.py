"""Sphinx configuration of flexarm's documentation.

Build (offline, warnings as errors; the tutorials and the gallery run while it builds)::

    .venv/bin/pip install ".[docs]"
    .venv/bin/python -m sphinx -W --keep-going -b html docs docs/_build/html

No network is used: no intersphinx inventories, no remote images, every figure is made by the
code during the build.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import types
import typing
from datetime import date
from pathlib import Path

import flexarm

HERE = Path(__file__).resolve().parent

project = "flexarm"
author = "the flexarm developers"
copyright = f"{date.today().year}, {author}"
release = flexarm.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_nb",
    "sphinx_design",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
exclude_patterns = [
    "_build",
    "_out",
    "**/_out",
    "Thumbs.db",
    ".DS_Store",
    "**.ipynb_checkpoints",
    "jupyter_execute",
]
root_doc = "index"
highlight_language = "text"  # literal blocks in docstrings are equations, not Python

# -- cross-references: every Python reference must resolve (a renamed or removed name fails the
# build); names of other libraries are not looked up (no intersphinx: the build is offline)
nitpicky = True
nitpick_ignore_regex = [
    ("py:mod", r"(flexarm\.)?(.*\.)?_\w+"),  # private modules (flexarm._kernels has its own page)
    (
        "py:.*",
        r"(numpy|np|scipy|control|matplotlib|plt|dask|distributed|numba|pathlib|typing|"
        r"collections|concurrent|sqlite3|argparse|os|io|enum|dataclasses|collections\.abc)\..*",
    ),
    (
        "py:.*",
        r"(Path|Any|Callable|Sequence|Iterable|Iterator|Mapping|Protocol|NamedTuple|"
        r"NDArray|ArrayLike|FloatArray|IntArray|Generator|Literal|Self|TextIO|BinaryIO)",
    ),
    (
        "py:class",
        r"(optional|default.*|array.*|ndarray|float|int|str|bool|dict|list|tuple|"
        r"callable|sequence|object|None|.*\(.*|.*\).*)",
    ),
]

# -- the API reference: one page per public module, found by walking the package, so a module
# added, split or renamed appears (or disappears) without editing these pages; each page documents
# what its module defines (names a package re-exports are documented once, where they are defined)


def public_modules() -> list[str]:
    names = ["flexarm"]
    for info in pkgutil.walk_packages(flexarm.__path__, "flexarm."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        names.append(info.name)
    return sorted(names)


def _summary(module: str) -> str:
    """The first sentence of a module's docstring, as plain text."""
    doc = (importlib.import_module(module).__doc__ or "").strip().split("\n\n")[0]
    return _escape_plain(" ".join(doc.split()))


def _has_page(canon: str, obj) -> bool:
    """Whether autodoc documents ``canon``: classes, functions and modules; data with a ``#:`` comment."""
    if isinstance(obj, (type, types.FunctionType, types.ModuleType)) or callable(obj):
        return True
    from sphinx.pycode import ModuleAnalyzer

    modname, _, name = canon.rpartition(".")
    try:
        return ("", name) in ModuleAnalyzer.for_module(modname).find_attr_docs()
    except Exception:
        return False


def _reexports(mod: types.ModuleType) -> list[tuple[str, str, bool]]:
    """(name, where it is defined, whether that has a page) of each name in a package's
    ``__all__`` defined elsewhere."""
    if not hasattr(mod, "__path__"):
        return []
    out = []
    for name in getattr(mod, "__all__", []):
        obj = getattr(mod, name, None)
        canon = _canonical(obj, f"{mod.__name__}.{name}") if obj is not None else None
        if canon and canon != f"{mod.__name__}.{name}" and not _private(canon):
            out.append((name, canon, _has_page(canon, obj)))
    return out


def write_api_pages() -> None:
    out = HERE / "api" / "generated"
    out.mkdir(parents=True, exist_ok=True)
    modules = public_modules()
    wanted = {f"{m}.rst" for m in modules} | {"modules.rst.inc"}
    for old in out.iterdir():
        if old.name not in wanted:
            old.unlink()
    for m in modules:
        mod = importlib.import_module(m)
        kind = "package" if hasattr(mod, "__path__") else "module"
        title = f"``{m}``"
        text = f"{title}\n{'=' * len(title)}\n\n.. automodule:: {m}\n"
        if m == "flexarm":
            text += "   :no-members:\n"
        if kind == "package":
            subs = [s for s in modules if s.startswith(m + ".") and s.count(".") == m.count(".") + 1]
            if subs:
                text += "\n.. rubric:: Modules\n\n" + "".join(f"* :mod:`{s}`: {_summary(s)}\n" for s in subs)
        reexports = _reexports(mod)
        if reexports:
            text += "\n.. rubric:: Names imported from here\n\n" + "".join(
                f"* :py:obj:`{m}.{name} <{canon}>`\n" if documented else f"* ``{m}.{name}`` (``{canon}``)\n"
                for name, canon, documented in reexports
            )
        page = out / f"{m}.rst"
        if not page.exists() or page.read_text() != text:  # unchanged pages keep their mtime
            page.write_text(text)
    table = ".. autosummary::\n\n" + "".join(f"   {m}\n" for m in modules)
    table += "\n.. toctree::\n   :hidden:\n\n" + "".join(f"   generated/{m}\n" for m in modules)
    inc = out / "modules.rst.inc"
    if not inc.exists() or inc.read_text() != table:
        inc.write_text(table)


# -- autodoc / autosummary / numpydoc
autosummary_generate = False
autodoc_default_options = {
    "members": True,
    "member-order": "bysource",
    "ignore-module-all": True,  # only what a module defines (see above)
    "undoc-members": True,  # every public name, a constant without a doc comment too
}
autodoc_typehints = "none"  # the numpydoc sections give types, shapes and units
autodoc_preserve_defaults = True
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

# -- MyST and myst-nb: notebooks in markdown, executed at build time; a failing cell fails the build
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
nb_execution_mode = os.environ.get("FLEXARM_DOCS_EXECUTE", "cache")
nb_execution_raise_on_error = True
nb_execution_timeout = 600
nb_execution_cache_path = os.path.join(os.path.dirname(__file__), "_build", ".jupyter_cache")
nb_merge_streams = True
nb_execution_show_tb = True

# -- HTML
html_theme = "pydata_sphinx_theme"
html_title = f"flexarm {release}"
html_static_path = ["_static"]
html_css_files = ["flexarm.css"]
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "use_edit_page_button": False,
    "icon_links": [],
}
html_show_sourcelink = False


# -- docstrings are plain-text numpydoc: |x| is an absolute value and f(**options) a call, not
# reStructuredText substitutions or emphasis; escaped here (outside ``literals`` and literal
# blocks) before numpydoc reads them, rather than in every docstring
_LITERAL = re.compile(r"(``.*?``)")
_VARARGS = re.compile(r"(?<![\w*`\\])(\*\*?)(?=[A-Za-z_]\w*\s*[),])")


def _escape_plain(text: str) -> str:
    parts = _LITERAL.split(text)
    for k in range(0, len(parts), 2):  # the even parts are outside ``literals``
        parts[k] = _VARARGS.sub(lambda m: "\\*" * len(m.group(1)), parts[k].replace("|", "\\|"))
    return "".join(parts)


_LIST_ITEM = re.compile(r"^\s*([*+-]|\d+[.)]|\(\w+\))\s")


def mark_literal_blocks(lines: list[str]) -> None:
    """An indented block after a blank line, below a plain paragraph: an equation, kept as typed.

    The module docstrings set equations as indented blocks; reStructuredText would read them as
    block quotes (lines joined) or definition lists. A " ::" after the paragraph makes them literal.
    """
    for k in range(1, len(lines) - 1):
        if lines[k].strip() or not lines[k + 1].strip():
            continue
        j = k - 1
        if not lines[j].strip():
            continue
        start = j
        while start > 0 and lines[start - 1].strip():
            start -= 1
        para_indent = len(lines[start]) - len(lines[start].lstrip())
        block_indent = len(lines[k + 1]) - len(lines[k + 1].lstrip())
        last = lines[j].rstrip()
        if (
            block_indent > para_indent
            and not last.endswith("::")
            and not _LIST_ITEM.match(lines[start])
            and not lines[start].lstrip().startswith((".. ", ">>>"))
            and not re.fullmatch(r"\s*[-=~^]{3,}\s*", last)
        ):
            lines[j] = last + " ::"


def escape_docstring(app, what, name, obj, options, lines: list[str]) -> None:
    if what == "module":
        mark_literal_blocks(lines)
    literal_indent = None  # inside a literal block (after "::") deeper than this indent
    for k, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if literal_indent is not None:
            if stripped and indent <= literal_indent:
                literal_indent = None
            else:
                continue
        table_row = stripped.startswith("|") and stripped.rstrip().endswith("|") and stripped.count("|") > 2
        if stripped.startswith((">>>", "...", "+-", "+=")) or table_row:
            continue
        lines[k] = _escape_plain(line)
        if stripped.endswith("::"):
            literal_indent = indent


# -- references to re-exported names (flexarm.SimulationResult, flexarm.observers.ESO, a name a
# module imported): resolved to the place where the object is defined and documented
def _locate(dotted: str):
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _defined_in(name: str, obj) -> str | None:
    """The public module whose source assigns ``name`` (for data: a dict, a tuple, a number)."""
    for m in public_modules():
        mod = importlib.import_module(m)
        if vars(mod).get(name) is obj:
            try:
                source = inspect.getsource(mod)
            except (OSError, TypeError):
                continue
            if re.search(rf"^{re.escape(name)}\s*[:=]", source, re.M):
                return f"{m}.{name}"
    return None


def _canonical(obj, dotted: str) -> str | None:
    if isinstance(obj, types.ModuleType):
        return obj.__name__
    mod, qual = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if isinstance(mod, str) and isinstance(qual, str) and mod.startswith("flexarm"):
        return f"{mod}.{qual}"
    return _defined_in(dotted.rsplit(".", 1)[-1], obj)


def _private(dotted: str) -> bool:
    return any(part.startswith("_") for part in dotted.split("."))


def resolve_reexport(app, env, node, contnode):
    """A reference to a re-exported name goes to where it is documented; a name that exists in
    the code but has no page (a private module's, a compiled function) is set as plain code."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip("~.")
    modname, classname = node.get("py:module"), node.get("py:class")
    candidates = [target]
    if modname:
        candidates.insert(0, f"{modname}.{target}")
        if classname:
            candidates.insert(0, f"{modname}.{classname}.{target}")
    for cand in candidates:
        if not cand.startswith("flexarm"):
            continue
        obj = _locate(cand)
        if obj is None:
            continue
        canon = _canonical(obj, cand)
        if canon and canon != cand and not _private(canon):
            domain = env.get_domain("py")
            found = domain.resolve_xref(
                env, node["refdoc"], app.builder, node["reftype"], canon, node, contnode
            )
            if found is not None:
                return found
        if _private(cand) or canon is None or _private(canon):
            return contnode
    # an instance attribute (set in __init__ or a dataclass field without a class default)
    for cand in candidates:
        owner, _, attr = cand.rpartition(".")
        cls = _locate(owner) if owner.startswith("flexarm") else None
        if (
            isinstance(cls, type)
            and attr in getattr(cls, "__annotations__", {})
            or (isinstance(cls, type) and re.search(rf"self\.{re.escape(attr)}\s*[:=]", _source(cls)))
        ):
            return contnode
    # last resort, a bare name that one public module defines (a docstring moved with its code
    # to a module that no longer imports the name)
    name = target.rsplit(".", 1)[-1]
    homes = {
        canon
        for m in public_modules()
        if (obj := vars(importlib.import_module(m)).get(name)) is not None
        and (canon := _canonical(obj, f"{m}.{name}"))
        and not _private(canon)
    }
    if len(homes) == 1 and "." not in target:
        domain = env.get_domain("py")
        return domain.resolve_xref(
            env, node["refdoc"], app.builder, node["reftype"], homes.pop(), node, contnode
        )
    return None


def _source(obj) -> str:
    try:
        return inspect.getsource(obj)
    except (OSError, TypeError):
        return ""


def skip_aliases(app, what, name, obj, skip, options):
    """Type aliases (FloatArray = NDArray[np.float64]) are not API: skipped."""
    alias = typing.get_origin(obj) is not None or type(obj).__module__ == "typing"
    if what == "module" and alias and not isinstance(obj, type):
        return True
    return None


def setup(app):
    app.connect("autodoc-skip-member", skip_aliases)
    app.connect("autodoc-process-docstring", escape_docstring, priority=400)
    app.connect("missing-reference", resolve_reexport)


write_api_pages()
