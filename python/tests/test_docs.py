"""The public API documents itself: every parameter of every public function
and class in ``action_transfer.__all__`` is described in its docstring, which
is what the generated reference (scripts/python-docs) shows."""

import inspect
import re

import pytest

import action_transfer as at


def _public_callables():
    for name in at.__all__:
        obj = getattr(at, name)
        if inspect.isfunction(obj):
            yield name, obj, obj
        elif inspect.isclass(obj):
            yield name, obj, obj.__init__
            for attr, member in vars(obj).items():
                if not attr.startswith("_") and inspect.isfunction(member):
                    yield f"{name}.{attr}", member, member


def _args_section(doc):
    """The names described under ``Args:`` or ``Attributes:`` (Google style)."""
    names = set()
    for m in re.finditer(r"^\s*(?:Args|Attributes):\s*$(.*?)(?=^\s*(?:Args|Returns|Raises|Attributes|Yields):|\Z)", doc, re.M | re.S):
        names |= set(re.findall(r"^\s{4,}(\w+):", m.group(1), re.M))
    return names


@pytest.mark.parametrize("name, documented, function", list(_public_callables()), ids=lambda v: v if isinstance(v, str) else "")
def test_every_parameter_is_documented(name, documented, function):
    doc = inspect.getdoc(documented) or ""
    assert doc.strip(), f"{name} has no docstring"
    try:
        params = [p for p in inspect.signature(function).parameters if p not in ("self", "args", "kwargs")]
    except (TypeError, ValueError):
        pytest.skip(f"{name}: no Python signature")
    if inspect.isclass(documented) and function is object.__init__:
        return
    missing = [p for p in params if p not in _args_section(doc)]
    assert not missing, f"{name}: parameters without a line under Args: {missing}"


def test_the_compiled_classes_document_their_methods():
    for cls in (at.ActionSet, at.ActionSpace):
        assert "Args:" in (cls.__doc__ or ""), f"{cls.__name__}: no Args section"
        for attr in ("full", "random_subset", "from_json", "to_json", "plain", "find"):
            member = getattr(cls, attr, None)
            if member is not None:
                assert (member.__doc__ or "").strip(), f"{cls.__name__}.{attr} has no docstring"


def test_functions_say_what_they_return_and_raise():
    for f in (at.transfer, at.learn, at.action_space_of):
        doc = inspect.getdoc(f)
        assert "Returns:" in doc and "Raises:" in doc, f.__name__
