"""Every msbook function and class that the book's chapters call has a numpy-style docstring.

The chapters' text twins, ``book/*.py``, are parsed with :mod:`ast` (nothing in them runs).
The objects they call are (a) the names imported with ``from msbook... import NAME`` and (b)
the attributes ``MOD.NAME`` of a module ``MOD`` imported from msbook (``from msbook.theory
import advice`` then ``advice.reliable_length(...)``, or ``import msbook as ms`` then
``ms.NAME`` and ``ms.plot.NAME``), followed down through submodules. Only functions and
classes defined in msbook whose names do not start with an underscore are kept; constants
such as ``ESTIMATORS`` are not.

Each object goes through :func:`numpydoc.validate.validate`, and none of these codes may appear:

- ``GL08``: the object has no docstring;
- ``PR01``: a parameter is not documented under ``Parameters``;
- ``PR02``: ``Parameters`` documents a parameter that does not exist;
- ``RT01``: there is no ``Returns`` section. This does not apply to classes, nor to functions
  whose return annotation is ``None``.

Importing msbook is all the test does with the package: no JAX computation runs.
"""

import ast
import importlib
import inspect
import re
import types
from pathlib import Path

import pytest
from numpydoc.validate import validate

BOOK = Path(__file__).resolve().parents[1] / "book"
SRC = Path(__file__).resolve().parents[1] / "src" / "msbook"
CHECKED_CODES = ("GL08", "PR01", "PR02", "RT01")


def _is_msbook_module(name: str) -> bool:
    """Whether ``name`` is msbook or one of its submodules."""
    return name == "msbook" or name.startswith("msbook.")


def _resolve(module_name: str, attribute: str) -> object | None:
    """The object ``module_name.attribute``: an attribute of the module, else its submodule."""
    module = importlib.import_module(module_name)
    if hasattr(module, attribute):
        return getattr(module, attribute)
    try:
        return importlib.import_module(f"{module_name}.{attribute}")
    except ImportError:
        return None


def _attribute_chain(node: ast.Attribute) -> tuple[str, list[str]] | None:
    """``a.b.c`` as ``("a", ["b", "c"])``; None where the chain does not start at a name."""
    attributes: list[str] = []
    current: ast.expr = node
    while isinstance(current, ast.Attribute):
        attributes.append(current.attr)
        current = current.value
    if not isinstance(current, ast.Name):
        return None
    return current.id, attributes[::-1]


def _called_objects(source: str) -> list[object]:
    """The msbook objects that the chapter ``source`` imports by name or uses as ``MOD.NAME``."""
    tree = ast.parse(source)
    modules: dict[str, types.ModuleType] = {}  # local name -> msbook module
    objects: list[object] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if not _is_msbook_module(alias.name):
                    continue
                if alias.asname is not None:
                    modules[alias.asname] = importlib.import_module(alias.name)
                else:  # ``import msbook.models`` binds ``msbook``
                    importlib.import_module(alias.name)
                    modules["msbook"] = importlib.import_module("msbook")
        elif isinstance(node, ast.ImportFrom):
            if node.level or node.module is None or not _is_msbook_module(node.module):
                continue
            for alias in node.names:
                obj = _resolve(node.module, alias.name)
                if isinstance(obj, types.ModuleType):
                    modules[alias.asname or alias.name] = obj
                elif obj is not None:
                    objects.append(obj)
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        chain = _attribute_chain(node)
        if chain is None or chain[0] not in modules:
            continue
        target: object = modules[chain[0]]
        for attribute in chain[1]:  # walk down through submodules to the first other object
            if not isinstance(target, types.ModuleType):
                break
            target = _resolve(target.__name__, attribute)
        if target is not None and not isinstance(target, types.ModuleType):
            objects.append(target)
    return objects


def _checked_name(obj: object) -> str | None:
    """The dotted name of a public function (jitted ones included) or class defined in msbook.

    None for anything else: constants, objects defined outside msbook, private names.
    """
    function = callable(obj) and inspect.isfunction(inspect.unwrap(obj))
    if not (function or inspect.isclass(obj)):
        return None
    module = getattr(obj, "__module__", None) or ""
    qualname = getattr(obj, "__qualname__", None) or ""
    if not _is_msbook_module(module) or not qualname:
        return None
    if any(part.startswith("_") for part in qualname.split(".")):
        return None
    return f"{module}.{qualname}"


def chapter_objects() -> dict[str, object]:
    """The checked objects that the chapters call, by dotted name, sorted."""
    found: dict[str, object] = {}
    for path in sorted(BOOK.glob("*.py")):
        for obj in _called_objects(path.read_text(encoding="utf-8")):
            name = _checked_name(obj)
            if name is not None:
                found[name] = obj
    return dict(sorted(found.items()))


def _returns_none(obj: object) -> bool:
    """Whether ``obj`` is annotated to return None."""
    try:
        annotation = inspect.signature(obj).return_annotation  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return annotation is None or annotation == "None"


def docstring_errors(name: str, obj: object) -> list[str]:
    """The checked numpydoc errors of the object ``obj`` importable as ``name``, as lines."""
    result = validate(name)
    skipped = {"RT01"} if inspect.isclass(obj) or _returns_none(obj) else set()
    return [
        f"{code}: {message}"
        for code, message in result["errors"]
        if code in CHECKED_CODES and code not in skipped
    ]


CHAPTER_OBJECTS = chapter_objects()


def test_the_chapters_call_msbook_objects():
    """The collection finds the objects the chapters call (a guard against finding none)."""
    assert len(CHAPTER_OBJECTS) >= 20
    assert "msbook.models.simulation.simulate" in CHAPTER_OBJECTS
    assert "msbook.theory.advice.reliable_length" in CHAPTER_OBJECTS  # used as ms.NAME
    assert "msbook.experiments.plotting.loss_by_horizon" in CHAPTER_OBJECTS  # ms.plot.NAME
    assert "msbook.book.paper_scale.load_summary" in CHAPTER_OBJECTS
    assert "msbook.book.explorer_figures.live_explorer" in CHAPTER_OBJECTS  # from msbook.book


def test_the_collection_reads_imports_and_module_attributes():
    """Both ways a chapter reaches an object are collected; constants are left out."""
    source = (
        "import msbook as ms\n"
        "from msbook.fit.estimators import ESTIMATORS\n"
        "from msbook.models.systems import LinearSystem\n"
        "from msbook.theory import advice\n"
        "from msbook.book import live_explorer\n"
        "ms.simulate(system, key, 2, 10)\n"
        "ms.models.grams.regression_grams\n"
        "ms.plot.loss_by_horizon(curves, curves)\n"
        "ms.lqr(system)\n"
        "advice.reliable_length(system, 3)\n"
        "advice.RELIABLE_FACTOR\n"
        "ms.CLIP_LEVEL\n"
    )
    names = {_checked_name(obj) for obj in _called_objects(source)}
    assert names - {None} == {
        "msbook.book.explorer_figures.live_explorer",
        "msbook.models.systems.LinearSystem",
        "msbook.models.simulation.simulate",
        "msbook.models.grams.regression_grams",
        "msbook.experiments.plotting.loss_by_horizon",
        "msbook.theory.control.lqr",
        "msbook.theory.advice.reliable_length",
    }


@pytest.mark.parametrize("name", list(CHAPTER_OBJECTS))
def test_docstring_documents_parameters_and_returns(name):
    """The docstring exists and documents every parameter and, if any, the return value."""
    errors = docstring_errors(name, CHAPTER_OBJECTS[name])
    assert not errors, f"{name}:\n" + "\n".join(errors)


def _undocumented_parameter(system, horizon):
    """The horizon of a system.

    Parameters
    ----------
    system : LinearSystem
        The system.

    Returns
    -------
    int
        The horizon.
    """
    return horizon


def test_the_check_reports_an_undocumented_parameter():
    """A docstring that leaves out a parameter fails the check with PR01."""
    name = f"{__name__}.{_undocumented_parameter.__qualname__}"
    errors = docstring_errors(name, _undocumented_parameter)
    assert any(error.startswith("PR01") and "horizon" in error for error in errors), errors


SUBSTITUTION = re.compile(r"(?<![|\w\\])\|(?![\s|])[^|\n]*(?<![\s|])\|(?![|\w])")
"""A reStructuredText substitution reference, ``|name|``: Sphinx fails the strict build on it
(an absolute value written with bars reads as one); norms ``||x||`` and spaced bars do not."""


def _docstrings(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                yield getattr(node, "name", path.stem), doc


def test_no_docstring_has_a_substitution_reference():
    """For ``|a| < 1`` in a docstring, which the API page's strict build rejects: none of the
    package's docstrings has one (the pattern is shown to match such a line)."""
    assert SUBSTITUTION.search("stable for |a| < 1") and not SUBSTITUTION.search("||G||^2")
    found = [
        (str(path.relative_to(SRC)), name, match.group(0))
        for path in sorted(SRC.rglob("*.py"))
        for name, doc in _docstrings(path)
        for match in SUBSTITUTION.finditer(doc)
    ]
    assert found == []


def _all_modules() -> list[types.ModuleType]:
    """Every module of msbook (the package, its layers and their modules), imported."""
    import pkgutil

    import msbook

    names = ["msbook"] + [
        info.name for info in pkgutil.walk_packages(msbook.__path__, prefix="msbook.")
    ]
    return [importlib.import_module(name) for name in sorted(names)]


def exported_objects() -> dict[str, object]:
    """The checked objects named in the ``__all__`` of a module, each at its defining module."""
    found: dict[str, object] = {}
    for module in _all_modules():
        for attribute in getattr(module, "__all__", ()):
            obj = getattr(module, attribute)
            name = _checked_name(obj)
            if name is not None:
                found[name] = obj
    return dict(sorted(found.items()))


EXPORTED_OBJECTS = exported_objects()


def test_every_module_declares_its_public_names():
    """Each module of msbook has an ``__all__``, and each of its names resolves."""
    for module in _all_modules():
        assert hasattr(module, "__all__"), module.__name__
        for attribute in module.__all__:
            assert getattr(module, attribute, None) is not None, f"{module.__name__}.{attribute}"


@pytest.mark.parametrize("name", [n for n in EXPORTED_OBJECTS if n not in CHAPTER_OBJECTS])
def test_every_exported_docstring_documents_parameters_and_returns(name):
    """What a module exports has the docstring the chapters' names have (numpydoc)."""
    errors = docstring_errors(name, EXPORTED_OBJECTS[name])
    assert not errors, f"{name}:\n" + "\n".join(errors)
