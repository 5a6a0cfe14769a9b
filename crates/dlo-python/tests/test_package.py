"""The package itself: its names, type stubs, py.typed and docstrings."""

import ast
import pathlib

import dlo

PACKAGE = pathlib.Path(dlo.__file__).parent
STUB_ONLY = {
    "ArrayLike",
    "FloatArray",
    "EstimatorName",
    "FitReport",
    "DecisionKind",
    "WindowKind",
    "DofName",
    "PriorUsage",
    "DecisionOptions",
    "WindowOptions",
    "ShapeFilterOptions",
    "PriorDof",
    "RegularisationOptions",
    "PriorOptions",
    "TravelOptions",
    "RecoveryOptions",
    "__version__",
}


def stub_tree():
    return ast.parse((PACKAGE / "__init__.pyi").read_text())


def test_py_typed_and_stubs_are_installed():
    # The tests run against the installed package, not the source tree.
    assert "site-packages" in PACKAGE.parts
    assert (PACKAGE / "py.typed").exists()
    assert (PACKAGE / "__init__.pyi").exists()


def test_stubs_declare_exactly_the_public_names():
    names = set()
    for node in stub_tree().body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign):
            names.add(node.target.id)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets)
    assert names - STUB_ONLY == set(dlo.__all__)


def test_stub_methods_exist_and_everything_has_a_docstring():
    for node in stub_tree().body:
        if not isinstance(node, (ast.ClassDef, ast.FunctionDef)) or node.name in STUB_ONLY:
            continue
        obj = getattr(dlo, node.name)
        assert obj.__doc__, node.name
        if isinstance(node, ast.ClassDef):
            for member in node.body:
                if isinstance(member, ast.FunctionDef) and member.name != "__init__":
                    assert hasattr(obj, member.name), f"{node.name}.{member.name}"
                    assert getattr(obj, member.name).__doc__, f"{node.name}.{member.name}"


def test_exceptions():
    assert issubclass(dlo.PlannerError, RuntimeError)
    assert issubclass(dlo.FitError, ValueError)
    assert dlo.PlannerError.__module__ == "dlo"
