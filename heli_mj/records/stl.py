"""Signal temporal logic: formulas parsed by rtamt, robustness evaluated with numpy.

A requirement is an STL formula in rtamt's discrete-time syntax (``always[10:20](...)``,
``eventually``, ``until``, ``once``, ``historically``, ``since``, ``prev``, ``next``,
``rise``, ``fall``, ``not``, ``and``, ``or``, ``->``/``implies``, ``iff``, ``xor``,
comparisons ``<= < >= > == !==`` of arithmetic on signals: ``+ - * /``, ``abs``).
Interval bounds are in seconds unless they carry a unit (``[500ms:1s]``) and must be a
whole number of control periods.

Why two engines. rtamt 0.4.10 (https://github.com/nickovic/rtamt, on PyPI) is the
monitor library: :func:`parse` uses its ANTLR grammar and abstract syntax tree, so the
language and its operator precedence are exactly rtamt's, and :func:`rtamt_robustness`
runs its offline interpreter, the reference semantics. That interpreter is pure Python
and costs 0.1-0.4 s per bounded operator on a 20 000-sample run (bounded ``until``
grows with the square of its window: 15 s for a 1 s window), more than the run itself.
:func:`robustness_signal` evaluates the same tree with numpy in a few milliseconds,
with rtamt's semantics to the bit, end-of-trace padding included
(``tests/test_requirements.py`` compares whole robustness signals on random traces):

- a comparison ``a <= b`` has robustness ``b - a`` (``>=``: ``a - b``; ``==``:
  ``-|a - b|``; ``!==``: ``|a - b|``), ``not`` negates, ``and``/``or`` take the min/max,
  ``a -> b`` is ``max(-a, b)``;
- ``always[a:b] phi`` at sample ``k`` is the min of ``phi`` over samples
  ``k + a/dt .. k + b/dt``; past the end of the trace the window is padded with +inf
  (always, historically, the left side of until/since) or -inf (eventually, once, the
  right side), as rtamt does; ``prev``/``next`` read +inf beyond the trace;
- unbounded ``always phi`` runs to the end of the trace; ``once``/``historically`` look
  back to its start.

The value of a requirement is its robustness at t = 0: positive when the run satisfies
it, negative when it violates it, and its magnitude the margin (in the units of the
compared signals).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from heli_mj.errors import InputError

RTAMT_VERSION = "0.4.10"  # the version the numpy semantics were checked against
INSTALL_HINT = "pip install 'heli-mj[falsify]'"


class STLError(ValueError, InputError):
    """A formula that cannot be monitored (one line)."""


@dataclass(frozen=True)
class Node:
    """One node of a formula: an operator, its operands and, if timed, its bounds (s)."""

    op: str
    args: tuple[Node, ...] = ()
    lo: float | None = None  # s; None: unbounded
    hi: float | None = None  # s
    value: float = 0.0  # a constant
    name: str = ""  # a signal name, or a comparison ("<=", ">=", "==", "!==")

    def signals(self) -> set[str]:
        """The signal names the formula reads."""
        out = {self.name} if self.op == "signal" else set()
        for a in self.args:
            out |= a.signals()
        return out


# What each operator is: value-valued (arithmetic) or formula-valued, and its arity.
_VALUE_OPS = {"signal": 0, "const": 0, "abs": 1, "add": 2, "sub": 2, "mul": 2, "div": 2}
_FORMULA_OPS = {
    "cmp": 2,
    "not": 1,
    "and": 2,
    "or": 2,
    "implies": 2,
    "iff": 2,
    "xor": 2,
    "always": 1,
    "eventually": 1,
    "historically": 1,
    "once": 1,
    "until": 2,
    "since": 2,
    "prev": 1,
    "next": 1,
    "rise": 1,
    "fall": 1,
}
_TIMED = frozenset({"always", "eventually", "historically", "once", "until", "since"})

# rtamt node class -> (op, timed)
_RTAMT_OPS = {
    "Variable": ("signal", False),
    "Constant": ("const", False),
    "Abs": ("abs", False),
    "Addition": ("add", False),
    "Subtraction": ("sub", False),
    "Multiplication": ("mul", False),
    "Division": ("div", False),
    "Predicate": ("cmp", False),
    "Neg": ("not", False),
    "Conjunction": ("and", False),
    "Disjunction": ("or", False),
    "Implies": ("implies", False),
    "Iff": ("iff", False),
    "Xor": ("xor", False),
    "Always": ("always", False),
    "Eventually": ("eventually", False),
    "Historically": ("historically", False),
    "Once": ("once", False),
    "Until": ("until", False),
    "Since": ("since", False),
    "Previous": ("prev", False),
    "Next": ("next", False),
    "Rise": ("rise", False),
    "Fall": ("fall", False),
    "TimedAlways": ("always", True),
    "TimedEventually": ("eventually", True),
    "TimedHistorically": ("historically", True),
    "TimedOnce": ("once", True),
    "TimedUntil": ("until", True),
    "TimedSince": ("since", True),
}
# rtamt's comparison enums (two modules, one numbering): value -> ours; strict and
# non-strict comparisons have the same robustness
_CMP = {0: "<=", 1: "<=", 2: "==", 3: "!==", 4: ">=", 5: ">="}


# ---------------------------------------------------------------------------
# Parsing (rtamt's grammar)
# ---------------------------------------------------------------------------


def _import_rtamt() -> Any:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # antlr 4.7 and rtamt import typing.io
            import rtamt
    except ImportError:
        raise STLError(f"requirements need the rtamt monitor library: {INSTALL_HINT}") from None
    return rtamt


def _identifiers(text: str) -> list[str]:
    """The identifiers of ``text`` as rtamt's own lexer reads them (keywords excluded)."""
    # antlr4 (rtamt's parser runtime) ships no type information
    from antlr4 import InputStream  # type: ignore[import-untyped]

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from rtamt.antlr.parser.stl.LtlLexer import LtlLexer

    lexer = LtlLexer(InputStream(text))
    lexer.removeErrorListeners()
    out = []
    for tok in lexer.getAllTokens():
        if LtlLexer.symbolicNames[tok.type] == "Identifier" and tok.text not in out:
            out.append(tok.text)
    return out


def parse(text: str, signals: Collection[str]) -> Node:
    """The formula ``text`` as a :class:`Node` tree, over the signal names ``signals``.

    Raises:
        STLError: rtamt is missing, a syntax error, an unknown signal, an unsupported
            operator, an arithmetic term where a formula belongs (or the reverse), or
            a bound that is negative or reversed.
    """
    if not isinstance(text, str) or not text.strip():
        raise STLError("expected a formula, e.g. 'always[10:20](abs(elev_err_deg) <= 1)'")
    rtamt = _import_rtamt()
    names = _identifiers(text)
    unknown = [n for n in names if n not in signals]
    if unknown:
        raise STLError(f"unknown signal {unknown[0]!r}; signals: {', '.join(sorted(signals))}")
    spec = rtamt.StlDiscreteTimeSpecification()
    for n in names:
        spec.declare_var(n, "float")
    spec.spec = text
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            spec.parse()
    except Exception as exc:  # noqa: BLE001 - rtamt raises several kinds for bad text
        msg = " ".join(str(exc).split()).removeprefix("RTAMT Exception:").strip()
        if "expecting {" in msg:
            msg = msg.split(" expecting {")[0]
        raise STLError(f"not a formula rtamt can parse ({msg or type(exc).__name__})") from None
    specs = list(getattr(spec.ast, "specs", []) or [])
    if len(specs) != 1:
        raise STLError("expected one formula")
    unit = getattr(spec.ast, "unit", "s") or "s"
    scale = dict(spec.ast.U)
    node = _convert(specs[0], unit, scale)
    _check_kind(node, formula=True)
    return node


def _seconds(value: Fraction, unit: str, default: str, scale: Mapping[str, int]) -> float:
    return float(Fraction(value) * scale[unit or default] / scale["s"])


def _convert(n: Any, unit: str, scale: Mapping[str, int]) -> Node:
    kind = type(n).__name__
    if kind not in _RTAMT_OPS:
        raise STLError(
            f"the operator {kind} is not supported; use always, eventually, "
            "until, once, historically, since, prev, next, rise, fall, not, "
            "and, or, implies, iff, xor, comparisons, + - * / and abs"
        )
    op, timed = _RTAMT_OPS[kind]
    if op == "signal":
        if getattr(n, "field", None):
            raise STLError(f"signal {n.var}.{n.field}: fields are not supported")
        return Node("signal", name=str(n.var))
    if op == "const":
        return Node("const", value=float(n.val))
    arity = _VALUE_OPS.get(op, _FORMULA_OPS.get(op))
    args = tuple(_convert(c, unit, scale) for c in list(n.children)[:arity])
    if op == "cmp":
        code = getattr(n.operator, "value", None)
        name = _CMP.get(code) if isinstance(code, int) else None
        if name is None:
            raise STLError(f"unknown comparison {n.operator}")
        return Node("cmp", args, name=name)
    if not timed:
        return Node(op, args)
    begin_unit, end_unit = n.begin_unit, n.end_unit  # rtamt: a bare bound takes the
    if not begin_unit:  # other bound's unit, two bare bounds the spec's unit (s)
        begin_unit = end_unit or unit
        end_unit = end_unit or unit
    lo = _seconds(n.begin, begin_unit, unit, scale)
    hi = _seconds(n.end, end_unit or begin_unit, unit, scale)
    if lo < 0 or hi < lo:
        raise STLError(f"{op}[{lo:g}:{hi:g}]: bounds must satisfy 0 <= lower <= upper")
    return Node(op, args, lo=lo, hi=hi)


def _describe(node: Node) -> str:
    return (
        node.name if node.op == "signal" else (f"{node.value:g}" if node.op == "const" else node.op)
    )


def _check_kind(node: Node, formula: bool) -> None:
    is_formula = node.op in _FORMULA_OPS
    if formula and not is_formula:
        raise STLError(
            f"expected a formula where {_describe(node)!r} stands (compare it: "
            "e.g. 'elev_deg <= 1')"
        )
    if not formula and is_formula:
        raise STLError(f"expected an arithmetic term where the formula {node.op!r} stands")
    for a in node.args:
        _check_kind(a, formula=node.op in _FORMULA_OPS and node.op != "cmp")


# ---------------------------------------------------------------------------
# Checks against a run's sampling
# ---------------------------------------------------------------------------


def horizon(node: Node, dt: float = 0.0) -> float:
    """How far ahead of t the formula looks (s); unbounded operators count 0 (they read
    to the end of whatever was recorded), ``next`` one period ``dt``."""
    inner = max((horizon(a, dt) for a in node.args), default=0.0)
    if node.op in ("always", "eventually", "until") and node.hi is not None:
        return node.hi + inner
    if node.op == "next":
        return dt + inner
    return inner


def samples(seconds: float, dt: float) -> int:
    """``seconds`` as a whole number of periods ``dt``; STLError if it is not one."""
    k = seconds / dt
    if abs(k - round(k)) > 1e-6 * max(1.0, abs(k)):
        raise STLError(
            f"the bound {seconds:g} s is not a whole number of control periods ({dt:g} s)"
        )
    return int(round(k))


def window_samples(node: Node, dt: float) -> tuple[int, int]:
    """The bounds of a bounded timed ``node`` as whole numbers of periods ``dt``."""
    if node.lo is None or node.hi is None:
        raise STLError(f"{node.op}: a bounded operator needs both bounds")
    return samples(node.lo, dt), samples(node.hi, dt)


def check_sampling(node: Node, dt: float) -> None:
    """STLError if a bound of ``node`` is not a whole number of periods ``dt``."""
    if node.op in _TIMED and node.hi is not None:
        window_samples(node, dt)
    for a in node.args:
        check_sampling(a, dt)


# ---------------------------------------------------------------------------
# Evaluation (numpy)
# ---------------------------------------------------------------------------

_INF = math.inf


def _forward(x: np.ndarray, w: int, pad: float, acc: Any, red: Any) -> np.ndarray:
    """``out[i] = red(x[i:i + w])``, with ``pad`` past the end (van Herk / Gil-Werman:
    block prefix and suffix reductions, O(n) whatever the window)."""
    n = x.shape[0]
    if w <= 1:
        return x.copy()
    m = -(-(n + w - 1) // w) * w
    xp = np.full(m, pad)
    xp[:n] = x
    blocks = xp.reshape(-1, w)
    pre = acc(blocks, axis=1).ravel()
    suf = acc(blocks[:, ::-1], axis=1)[:, ::-1].ravel()
    return red(suf[:n], pre[w - 1 : w - 1 + n])


def _future_window(x: np.ndarray, a: int, b: int, pad: float, acc: Any, red: Any) -> np.ndarray:
    """``out[i] = red(x[i + a .. i + b])`` (padded with ``pad`` past the end)."""
    n = x.shape[0]
    f = _forward(x, b - a + 1, pad, acc, red)
    out = np.full(n, pad)
    if a < n:
        out[: n - a] = f[a:]
    return out


def _past_window(x: np.ndarray, a: int, b: int, pad: float, acc: Any, red: Any) -> np.ndarray:
    """``out[i] = red(x[i - b .. i - a])`` (padded with ``pad`` before the start)."""
    n = x.shape[0]
    xp = np.concatenate([np.full(b, pad), x])
    return _forward(xp, b - a + 1, pad, acc, red)[:n]


def _until(l: np.ndarray, r: np.ndarray, a: int, b: int | None) -> np.ndarray:
    """``max over m in [a, b] of min(r[i + m], min(l[i .. i + m - 1]))`` (rtamt's until)."""
    n = l.shape[0]
    if b is None:  # unbounded: rho[i] = max(r[i], min(l[i], rho[i + 1]))
        out = np.empty(n)
        nxt = -_INF
        lv, rv = l.tolist(), r.tolist()
        for i in range(n - 1, -1, -1):
            v = min(lv[i], nxt)
            nxt = rv[i] if rv[i] > v else v
            out[i] = nxt
        return out
    lp = np.concatenate([l, np.full(b + 1, _INF)])
    rp = np.concatenate([r, np.full(b + 1, -_INF)])
    left = np.full(n, _INF)
    out = np.full(n, -_INF)
    for m in range(b + 1):
        if m >= a:
            np.maximum(out, np.minimum(rp[m : m + n], left), out=out)
        np.minimum(left, lp[m : m + n], out=left)
    return out


def _since(l: np.ndarray, r: np.ndarray, a: int, b: int | None) -> np.ndarray:
    """``max over m in [a, b] of min(r[i - m], min(l[i - m + 1 .. i]))`` (rtamt's since)."""
    n = l.shape[0]
    if b is None:  # unbounded: rho[i] = max(r[i], min(l[i], rho[i - 1]))
        out = np.empty(n)
        prev = -_INF
        lv, rv = l.tolist(), r.tolist()
        for i in range(n):
            v = min(lv[i], prev)
            prev = rv[i] if rv[i] > v else v
            out[i] = prev
        return out
    lp = np.concatenate([np.full(b + 1, _INF), l])
    rp = np.concatenate([np.full(b + 1, -_INF), r])
    left = np.full(n, _INF)
    out = np.full(n, -_INF)
    for m in range(b + 1):
        s = b + 1 - m
        if m >= a:
            np.maximum(out, np.minimum(rp[s : s + n], left), out=out)
        np.minimum(left, lp[s : s + n], out=left)
    return out


def _shift(x: np.ndarray, k: int, pad: float) -> np.ndarray:
    """``x`` moved ``k`` samples (k > 0: the next values, k < 0: the previous)."""
    if k > 0:
        return np.concatenate([x[k:], np.full(min(k, x.shape[0]), pad)])
    return np.concatenate([np.full(min(-k, x.shape[0]), pad), x[: x.shape[0] + k]])


def robustness_signal(node: Node, env: Mapping[str, np.ndarray], dt: float, n: int) -> np.ndarray:
    """The robustness (or, for an arithmetic term, the value) of ``node`` at every sample.

    Args:
        node: A parsed formula (:func:`parse`).
        env: Signal name -> float array of ``n`` samples, one every ``dt`` seconds.
        dt: The sampling period (s); interval bounds are converted with it.
        n: The number of samples.
    """
    op, args = node.op, node.args

    def ev(k: int) -> np.ndarray:
        return robustness_signal(args[k], env, dt, n)

    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if op == "signal":
            x = np.asarray(env[node.name], dtype=np.float64)
            if x.shape != (n,):
                raise STLError(f"signal {node.name}: expected {n} samples, got {x.shape}")
            return x
        if op == "const":
            return np.full(n, node.value)
        if op == "abs":
            return np.abs(ev(0))
        if op in ("add", "sub", "mul", "div"):
            a, b = ev(0), ev(1)
            return {"add": np.add, "sub": np.subtract, "mul": np.multiply, "div": np.divide}[op](
                a, b
            )
        if op == "cmp":
            a, b = ev(0), ev(1)
            if node.name == "<=":
                return b - a
            if node.name == ">=":
                return a - b
            return -np.abs(a - b) if node.name == "==" else np.abs(a - b)
        if op == "not":
            return -ev(0)
        if op in ("and", "or", "implies", "iff", "xor"):
            a, b = ev(0), ev(1)
            if op == "and":
                return np.minimum(a, b)
            if op == "or":
                return np.maximum(a, b)
            if op == "implies":
                return np.maximum(-a, b)
            return -np.abs(a - b) if op == "iff" else np.abs(a - b)
        if op in ("always", "eventually", "historically", "once"):
            x = ev(0)
            is_min = op in ("always", "historically")
            acc = np.minimum.accumulate if is_min else np.maximum.accumulate
            red = np.minimum if is_min else np.maximum
            pad = _INF if is_min else -_INF
            future = op in ("always", "eventually")
            if node.hi is None:
                return acc(x[::-1])[::-1] if future else acc(x)
            lo_k, hi_k = window_samples(node, dt)
            window = _future_window if future else _past_window
            return window(x, lo_k, hi_k, pad, acc, red)
        if op in ("until", "since"):
            l, r = ev(0), ev(1)
            span: tuple[int, int | None] = (
                window_samples(node, dt) if node.hi is not None else (0, None)
            )
            return (_until if op == "until" else _since)(l, r, span[0], span[1])
        if op == "prev":
            return _shift(ev(0), -1, _INF)
        if op == "next":
            return _shift(ev(0), 1, _INF)
        if op == "rise":
            x = ev(0)
            return np.minimum(-_shift(x, -1, -_INF), x)
        if op == "fall":
            x = ev(0)
            return np.minimum(_shift(x, -1, _INF), -x)
    raise STLError(f"unknown operator {op!r}")


def robustness(node: Node, env: Mapping[str, np.ndarray], dt: float, n: int) -> float:
    """The robustness of ``node`` at t = 0 (the value of a requirement on a run).

    The outermost operators are reduced directly at t = 0 (a top-level
    ``always[10:20]`` is one min over its window), the rest through
    :func:`robustness_signal`: the same number, faster.
    """
    if n < 1:
        raise STLError("a signal of no samples has no robustness")
    op = node.op
    with np.errstate(invalid="ignore"):
        if op in ("always", "eventually"):
            x = robustness_signal(node.args[0], env, dt, n)
            red = np.min if op == "always" else np.max
            pad = _INF if op == "always" else -_INF
            if node.hi is None:
                return float(red(x))
            lo_k, hi_k = window_samples(node, dt)
            window = x[lo_k : hi_k + 1]
            return float(red(window)) if window.size else pad
        if op in ("and", "or", "implies", "iff", "xor", "not"):
            vals = [robustness(a, env, dt, n) for a in node.args]
            if op == "not":
                return -vals[0]
            a, b = vals
            return {
                "and": lambda: _nanmin(a, b),
                "or": lambda: _nanmax(a, b),
                "implies": lambda: _nanmax(-a, b),
                "iff": lambda: -abs(a - b),
                "xor": lambda: abs(a - b),
            }[op]()
    return float(robustness_signal(node, env, dt, n)[0])


def _nanmin(a: float, b: float) -> float:
    return float(np.minimum(a, b))  # NaN-propagating, as numpy's elementwise min


def _nanmax(a: float, b: float) -> float:
    return float(np.maximum(a, b))


# ---------------------------------------------------------------------------
# The reference: rtamt's own offline interpreter
# ---------------------------------------------------------------------------


def rtamt_robustness(text: str, env: Mapping[str, np.ndarray], dt: float) -> np.ndarray:
    """The robustness signal of ``text`` by rtamt's discrete-time offline interpreter.

    Slow (pure Python); the reference :func:`robustness_signal` is checked against.
    The sampling period is given to rtamt in whole nanoseconds, so bounds such as 0.3 s
    on a 1 ms period stay exact.
    """
    rtamt = _import_rtamt()
    names = _identifiers(text)
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in names:
        spec.declare_var(name, "float")
    spec.spec = text
    spec.set_sampling_period(int(round(dt * 1e9)), "ns", 0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec.parse()
    n = len(next(iter(env.values()))) if env else 0
    if n < 2:
        raise STLError("rtamt's offline interpreter needs two samples or more")
    data: dict[str, Any] = {"time": [k * dt for k in range(n)]}
    for name in names:
        data[name] = [float(v) for v in np.asarray(env[name], dtype=np.float64)]
    out = spec.evaluate(data)
    return np.array([float(v) for _, v in out], dtype=np.float64)
