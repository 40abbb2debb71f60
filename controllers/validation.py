"""One validation layer for every input family: pydantic models and one error formatter.

Scenario files, gains files, run settings, study files and report options are each a
pydantic v2 model with ``extra`` fields forbidden, strict types (a boolean is never a
number, a string never a number), non-finite numbers refused and the bounds declared
on the field. A model validates once, on construction. :func:`one_line` turns a
``pydantic.ValidationError`` into the one line every heli-mj input error has::

    <source>: <where>: <what>

e.g. ``case.toml: fault[2].end: must be > onset (3.0 s), got 3.0``. ``where`` is the
path of the field in the file (lists counted from 1, as a reader counts entries);
``what`` says what was expected and what came.

Why pydantic: it is the most widely used validation library for Python, its v2 core
is fast enough to validate a study's thousands of run settings, it reports every
error with its location and input, and ``model_json_schema()`` documents each file
format for free; msgspec is faster but has no per-field custom messages, and attrs
with cattrs would need the location bookkeeping written here by hand.
"""

from __future__ import annotations

import math
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError

__all__ = [
    "STRICT",
    "Model",
    "one_line",
    "where",
    "Finite",
    "Positive",
    "NonNegative",
    "Count",
    "Name",
    "bounded",
    "bounds",
    "FINITE",
]

#: Model configuration of every input model.
STRICT = ConfigDict(
    extra="forbid", strict=True, allow_inf_nan=False, frozen=True, validate_default=True
)

#: Configuration of validated frozen dataclasses (parameters, options); a field's
#: attribute docstring is its description (``heli-mj run --list-settings`` prints it).
STRICT_DATACLASS = ConfigDict(
    extra="forbid",
    strict=True,
    allow_inf_nan=False,
    validate_default=False,
    use_attribute_docstrings=True,
)

# A number larger than this in magnitude is refused where no tighter bound is declared:
# such values pass float arithmetic only to overflow later (draws, hashes, plots).
HUGE = 1e12


class Model(BaseModel):
    """Base of the input models: strict, frozen, no unknown keys."""

    model_config = STRICT


def _finite(x: float) -> float:
    if not math.isfinite(x) or abs(x) > HUGE:
        raise ValueError(f"must be a finite number of magnitude <= {HUGE:g}")
    return x


Finite = Annotated[float, AfterValidator(_finite)]
Positive = Annotated[float, Field(gt=0), AfterValidator(_finite)]
NonNegative = Annotated[float, Field(ge=0), AfterValidator(_finite)]
Count = Annotated[int, Field(ge=0)]


def _name(text: str) -> str:
    if not text.strip():
        raise ValueError("must be a non-empty string")
    if not text.isprintable():
        raise ValueError(f"must be printable text (no control characters), got {text!r}")
    return text


#: A name shown in titles, tables and terminal lines: printable, 1 to 200 characters.
Name = Annotated[str, Field(min_length=1, max_length=200), AfterValidator(_name)]


def bounds(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> Any:
    """The declared bounds (and unit) of a float field, as ``Annotated`` metadata.

    Written before :data:`FINITE`, as in ``Annotated[float, bounds(0, 1, unit="s"), FINITE]``
    (a type checker reads the field as a ``float``; pydantic checks the bounds, then
    finiteness). Returns a ``pydantic.fields.FieldInfo`` (typed ``Any`` as pydantic's
    ``Field`` is).
    """
    return Field(
        gt=lo if lo_open else None,
        ge=None if lo_open else lo,
        lt=hi if hi_open else None,
        le=None if hi_open else hi,
        json_schema_extra={"unit": unit} if unit else None,
    )


#: ``Annotated`` metadata: a finite number of magnitude at most :data:`HUGE`.
FINITE = AfterValidator(_finite)


def bounded(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> Any:
    """A finite float with declared bounds, e.g. ``bounded(0, 1)`` or ``bounded(0, lo_open=True)``.

    The same type as ``Annotated[float, bounds(...), FINITE]``; a type checker accepts only
    that spelling in an annotation.
    """
    return Annotated[float, bounds(lo, hi, lo_open=lo_open, hi_open=hi_open, unit=unit), FINITE]


def where(loc: Sequence[Any]) -> str:
    """``('fault', 0, 'onset')`` -> ``fault[1].onset`` (lists counted from 1)."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part + 1}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _strip(annotation: Any) -> tuple[Any, Any]:
    """``(origin, args)`` of an annotation, through ``Annotated`` and ``Optional``."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    while origin is Annotated:
        annotation = args[0]
        origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in args if a is not type(None)]
        if len(members) == 1:
            return _strip(members[0])
    return origin, args


def _discriminator(annotation: Any) -> str | None:
    if typing.get_origin(annotation) is Annotated:
        for meta in typing.get_args(annotation)[1:]:
            d = getattr(meta, "discriminator", None)
            if isinstance(d, str):
                return d
    return None


def _union_member(annotation: Any, part: Any) -> Any:
    """The member of a union annotation that ``part`` (a tag or class name) selects, or None."""
    if not isinstance(part, str):
        return None
    origin, members = _strip(annotation)
    if origin not in (typing.Union, types.UnionType):
        return None
    key = _discriminator(annotation)
    for m in members:
        fields = getattr(m, "model_fields", None) or {}
        if key and key in fields and part in typing.get_args(fields[key].annotation):
            return m
        if getattr(m, "__name__", None) == part:
            return m
    return None


def _walk(model: Any, loc: Sequence[Any]) -> tuple[list[Any], Any]:
    """The location without pydantic's union tags, and the model holding its last part.

    A discriminated union puts the tag of the member into the location
    (``('fault', 0, 'drift', 'coeffs')``); a reader's location has no such part.
    """
    clean: list[Any] = []
    annotation: Any = model
    holder: Any = model if isinstance(model, type) else None
    for part in loc:
        member = _union_member(annotation, part)
        if member is not None:
            annotation = holder = member
            continue
        clean.append(part)
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            holder = annotation
            field = annotation.model_fields.get(part) if isinstance(part, str) else None
            annotation = field.annotation if field is not None else None
            if field is not None:
                for meta in field.metadata:
                    if isinstance(getattr(meta, "discriminator", None), str):
                        annotation = Annotated[annotation, meta]
            continue
        origin, args = _strip(annotation)
        if origin in (list, tuple) and args:
            annotation = args[0]
        elif origin is dict and len(args) == 2:
            annotation = args[1]
        else:
            annotation = None
    return clean, holder


def _got(value: Any) -> str:
    if isinstance(value, bool):
        return f"got {'true' if value else 'false'} (a boolean)"
    if isinstance(value, str):
        return f"got the string {value!r}"
    if isinstance(value, dict):
        return "got a table"
    if isinstance(value, list | tuple):
        return f"got a list of {len(value)}"
    text = repr(value)
    return f"got {text if len(text) <= 60 else text[:57] + '...'}"


_PHRASES = {
    "float_type": "must be a number",
    "int_type": "must be an integer",
    "string_type": "must be a string",
    "bool_type": "must be true or false",
    "list_type": "must be a list",
    "tuple_type": "must be a list",
    "dict_type": "must be a table",
    "model_type": "must be a table",
    "dataclass_type": "must be a table",
    "finite_number": "must be a finite number",
    "missing": "required",
    "too_short": "has too few entries",
    "too_long": "has too many entries",
}


def describe(err: Mapping[str, Any]) -> str:
    """The ``what`` of one pydantic error (see the module docstring)."""
    kind = err["type"]
    ctx = err.get("ctx") or {}
    value = err.get("input")
    if kind in ("value_error", "assertion_error"):
        return str(ctx.get("error", err["msg"]))
    if kind in ("greater_than_equal", "greater_than", "less_than_equal", "less_than"):
        op = {
            "greater_than_equal": ">=",
            "greater_than": ">",
            "less_than_equal": "<=",
            "less_than": "<",
        }[kind]
        bound = next(iter(ctx.values())) if ctx else "?"
        return f"must be {op} {bound}, {_got(value)}"
    if kind == "literal_error":
        return f"must be one of {ctx.get('expected', '?')}, {_got(value)}"
    if kind in ("too_short", "too_long"):
        lo, hi = ctx.get("min_length"), ctx.get("max_length")
        span = f"{lo} to {hi}" if hi is not None and lo is not None else (lo or hi)
        return f"needs {span} entries, got {ctx.get('actual_length', '?')}"
    if kind == "union_tag_invalid":
        return f"must be one of {ctx.get('expected_tags', '?')}, got {ctx.get('tag')!r}"
    if kind == "union_tag_not_found":
        return f"needs the key {ctx.get('discriminator', '?')}"
    phrase = _PHRASES.get(kind)
    if phrase:
        return phrase if kind == "missing" else f"{phrase}, {_got(value)}"
    return f"{err['msg']}, {_got(value)}"


def one_line(
    exc: ValidationError,
    source: str = "",
    model: object | None = None,
    prefix: Iterable[Any] = (),
) -> str:
    """``source: where: what`` for the first error of ``exc`` (one line).

    ``model`` is what was validated: a model class, or an annotation such as a union of them.

    ``prefix`` is prepended to every location (a model validated inside a larger file).
    """
    err = exc.errors(include_url=False)[0]
    loc, holder = _walk(model, err["loc"]) if model is not None else (list(err["loc"]), None)
    if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
        loc.append(str((err.get("ctx") or {}).get("discriminator", "kind")).strip("'\""))
    if err["type"] in ("extra_forbidden", "unexpected_keyword_argument"):
        fields = getattr(holder, "model_fields", None) or getattr(
            holder, "__pydantic_fields__", None
        )
        allowed = [f.alias or name for name, f in fields.items()] if fields else []
        what = "unknown key" + (f" (allowed: {', '.join(allowed)})" if allowed else "")
    else:
        what = describe(err)
    at = (*prefix, *loc)
    text = f"{where(at)}: {what}" if at else what
    text = " ".join(text.split())
    return f"{source}: {text}" if source else text


def one_line_errors(error: type[Exception]) -> Any:
    """Class decorator: a pydantic dataclass whose bad construction raises ``error``.

    The message is one line ``ClassName.field: what`` (the class is its own source).
    """

    def wrap(cls: Any) -> Any:
        init = cls.__init__

        def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
            try:
                init(self, *args, **kwargs)
            except ValidationError as exc:
                raise error(f"{cls.__name__}.{one_line(exc, '', cls)}") from None

        __init__.__doc__ = init.__doc__
        cls.__init__ = __init__
        return cls

    return wrap
