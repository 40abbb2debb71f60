"""The public controller interface, and how the loop calls a controller.

A controller on the rig (``docs/controllers.md``) is any object with::

    Ts: float                                  # s, its sample time (the control period)
    reset() -> None                            # called once before a run
    step(t, y, r) -> u0                        # (2,) volts [front, back]
    signal_shapes: dict[str, tuple[int, ...]]  # optional: named internal signals
    signals() -> dict[str, array-like]         # optional: their values after step()
    kernel() -> (tick, constants, state)       # optional: a compiled fast path

``t`` is the sample time (s), ``y`` the measured output ``[eps, p, eps', p', lambda,
lambda']`` as the sensor chain delivers it, ``r`` the reference in the same order
(zeros for the paper's regulation task). Nothing of the plant reaches a controller.
The optional ``kernel()`` returns a numba-compiled function of the signature
``tick(t, y, r, constants, state, u_out, sig_out)`` (:func:`heli_mj.loop.kernel.tick_signature`)
and its two float arrays; the compiled loop then runs the controller without Python.

:class:`PythonTick` adapts any controller to that calling convention for the plain
loop: it copies ``y`` and ``r`` (a controller may keep them), checks what ``step``
returns and flattens ``signals()``. A controller that raises, returns the wrong
shape or a signal that does not match its declaration raises :class:`ControllerError`
with one line naming the controller; a non-finite command is not an error but ends
the run as diverged ("controller output is not finite"). A ``SystemExit`` or
``KeyboardInterrupt`` that the controller raises itself (not a signal) is its failure
too: a :class:`ControllerError` with ``exited`` set, which ends the run as failed
with the reason (:mod:`heli_mj.loop.simulate`). Every call into the controller is
marked (:data:`heli_mj.loop.usercode.USER_CODE`), so that a signal ends even a hung
``step()``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from heli_mj.errors import InputError, one_line
from heli_mj.loop.usercode import USER_CODE, SignalInterrupt, is_signal

if TYPE_CHECKING:
    from heli_mj.tasks.derivatives import ReferenceFunction

#: Signal values a controller may declare in all: the log's ``/controller`` message
#: holds ``t`` and one field per value, and a protobuf message of this encoding at
#: most 2047 fields (a field number of two varint bytes).
MAX_SIGNAL_VALUES = 2046


class Controller(Protocol):
    """The interface above as a type: what every controller has.

    The optional members (``signal_shapes``, ``signals()``, ``kernel()``,
    ``reference_order``, ``travel_free``, ``name``) are no part of it: the loop reads
    them with ``getattr`` where present. :func:`check_controller` checks an object
    against the interface at run time (user code is not type-checked).
    """

    @property
    def Ts(self) -> float:
        """Its sample time, s (the control period)."""
        ...

    def reset(self) -> None:
        """Called once before a run."""
        ...

    def step(self, t: float, y: np.ndarray, r: np.ndarray) -> object:
        """The command ``u0`` at ``t``: two real numbers, volts [front, back] (checked by
        the loop)."""
        ...


class ControllerError(ValueError, InputError):
    """A controller that cannot run (one line, naming the controller).

    ``t`` is the time (s) of the control period in which it failed while running, None
    when it failed before the loop: the loop keeps the periods before ``t``.
    """

    t: float | None = None
    #: True when the controller raised ``SystemExit`` or ``KeyboardInterrupt`` itself:
    #: the run ends as failed, with its files, rather than as bad input.
    exited: bool = False


def user_code_error(
    name: str, call: str, exc: BaseException, t: float | None = None
) -> ControllerError:
    """The one line for user code whose ``call`` (``"step()"``) raised ``exc`` (at the
    time ``t``, s); a real signal is re-raised: it is the command's, not the controller's."""
    if is_signal(exc):
        raise exc
    when = "" if t is None else f" at t = {t:.4f} s:"
    err = ControllerError(
        f"controller {name}: {call} raised{when} {type(exc).__name__}: {one_line(exc, limit=240, with_type=False)}"
    )
    err.exited = isinstance(exc, SystemExit | KeyboardInterrupt)
    return err


def controller_name(controller: object) -> str:
    """How messages name a controller: its ``name`` attribute, else its class."""
    name = getattr(controller, "name", None)
    if isinstance(name, str) and name:
        return name
    return type(controller).__qualname__


def signal_shapes(controller: object) -> dict[str, tuple[int, ...]]:
    """The declared ``signal_shapes`` of a controller, checked ({} if none)."""
    shapes = getattr(controller, "signal_shapes", None) or {}
    name = controller_name(controller)
    if not isinstance(shapes, Mapping):
        raise ControllerError(
            f"controller {name}: signal_shapes must be a dict of "
            f"name -> shape, got {type(shapes).__name__}"
        )
    out: dict[str, tuple[int, ...]] = {}
    for key, shape in shapes.items():
        if not isinstance(key, str) or not key.isidentifier():
            raise ControllerError(f"controller {name}: signal name {key!r} is not an identifier")
        try:
            shape = tuple(int(s) for s in shape)
        except TypeError:
            raise ControllerError(
                f"controller {name}: signal {key!r}: shape must be a tuple of ints, got {shape!r}"
            ) from None
        if any(s <= 0 for s in shape) or len(shape) > 2:
            raise ControllerError(
                f"controller {name}: signal {key!r}: shape {shape} is not "
                "a scalar (), a vector (n,) or a matrix (n, m)"
            )
        out[key] = shape
    total = sum(math.prod(s) for s in out.values())
    if total > MAX_SIGNAL_VALUES:
        raise ControllerError(
            f"controller {name}: signal_shapes declare {total} values; at "
            f"most {MAX_SIGNAL_VALUES} are logged"
        )
    flat: dict[str, str] = {"t": "t"}
    for key, shape in out.items():
        for index in np.ndindex(*shape) if shape else [()]:
            field = key + "".join(f"_{i}" for i in index)
            if field in flat:
                raise ControllerError(
                    f"controller {name}: signal {key!r} flattens to "
                    f"{field!r}, which {flat[field]!r} also gives (or is "
                    "the time column t)"
                )
            flat[field] = key
    if out and not callable(getattr(controller, "signals", None)):
        raise ControllerError(f"controller {name}: declares signal_shapes but has no signals()")
    return out


def check_controller(controller: object, Ts: float) -> None:
    """Raise :class:`ControllerError` unless ``controller`` has the interface and period ``Ts``."""
    name = controller_name(controller)
    if isinstance(controller, type):
        raise ControllerError(
            f"controller {controller.__qualname__}: is the class {controller.__qualname__}, "
            "not an instance of it (the factory must return "
            f"{controller.__qualname__}(...))"
        )
    for attr in ("reset", "step"):
        if not callable(getattr(controller, attr, None)):
            raise ControllerError(f"controller {name}: has no {attr}() method")
    period = getattr(controller, "Ts", None)
    if isinstance(period, bool) or not isinstance(period, int | float):
        raise ControllerError(f"controller {name}: Ts must be a number of seconds, got {period!r}")
    if not (math.isfinite(period) and period > 0):
        raise ControllerError(
            f"controller {name}: Ts must be a positive, finite number of seconds, got {period!r}"
        )
    if abs(float(period) - Ts) > 1e-12:
        raise ControllerError(
            f"controller {name}: its period Ts = {period} s differs from the "
            f"plant's control period {Ts} s"
        )
    signal_shapes(controller)


class PythonTick:
    """A controller as a loop stage ``tick(t, y, r, cc, cs, u_out, sig_out)`` (plain loop)."""

    def __init__(self, controller: Controller, reference: object = None) -> None:
        from heli_mj.tasks import derivatives
        from heli_mj.tasks.reference import reference_value

        self.controller = controller
        self.name = controller_name(controller)
        self.shapes = signal_shapes(controller)
        try:
            self.order = derivatives.reference_order(controller)
        except ValueError as exc:
            raise ControllerError(f"controller {self.name}: {exc}") from None
        self.width_r = derivatives.width(self.order)
        self.fields: list[tuple[str, int, int, tuple[int, ...]]] = []
        off = 0
        for key, shape in self.shapes.items():
            size = int(np.prod(shape)) if shape else 1
            self.fields.append((key, off, size, shape))
            off += size
        self.width = off
        self._step = controller.step
        self._signals: Callable[[], Mapping[str, Any]] | None = (
            getattr(controller, "signals", None) if self.fields else None
        )
        self._fast = (
            None
            if any(len(shape) > 1 for shape in self.shapes.values())
            else [(key, size, len(shape) == 1) for key, _, size, shape in self.fields]
        )
        # a reference given as a Python callable (the plain loop only): it replaces the
        # table's r in place, so the record holds it too
        self._reference: ReferenceFunction | None = (
            None if reference is None else derivatives.as_reference_function(reference)
        )
        self._higher = np.zeros(self.width_r - 6)
        self._reference_value = reference_value  # checks each value

    def __call__(
        self,
        t: float,
        y: np.ndarray,
        r: np.ndarray,
        cc: np.ndarray,
        cs: np.ndarray,
        u_out: np.ndarray,
        sig: np.ndarray,
    ) -> None:
        try:
            self._sample(t, y, r, u_out, sig)
        except (ControllerError, SignalInterrupt) as exc:
            exc.t = t  # the periods before t are whole
            raise

    def _sample(
        self, t: float, y: np.ndarray, r: np.ndarray, u_out: np.ndarray, sig: np.ndarray
    ) -> None:
        reference = self._reference
        if reference is not None:
            self._reference_into(reference, t, r)
        rr = r.copy() if self.order == 1 else np.concatenate((r, self._higher))
        try:
            with USER_CODE:
                # what user code returned, of any type: examined by its type below
                u: Any = self._step(t, y.copy(), rr)
        except BaseException as exc:  # noqa: BLE001 - any failure of user code is one line
            raise user_code_error(self.name, "step()", exc, t) from None
        tu = type(u)
        # the common case, copied without a conversion: two real numbers as a float array
        # or a list/tuple of Python floats or ints (never bools, strings or complex)
        if (tu is np.ndarray and u.shape == (2,) and u.dtype.kind in "fiu") or (
            (tu is list or tu is tuple)
            and len(u) == 2
            and type(u[0]) in _REAL_TYPES
            and type(u[1]) in _REAL_TYPES
        ):
            u_out[0] = u[0]
            u_out[1] = u[1]
        else:
            self._convert_output(u, u_out)
        signals = self._signals
        if signals is not None:
            self._copy_signals(signals, t, sig)

    def _reference_into(self, reference: ReferenceFunction, t: float, r: np.ndarray) -> None:
        v = self._reference_value(reference, t)
        r[:] = v[:6]
        self._higher[:] = v[6 : self.width_r] if v.shape[0] > 6 else 0.0

    def _convert_output(self, u: Any, u_out: np.ndarray) -> None:
        a = _real_numbers(u)
        if a is None:
            raise ControllerError(
                f"controller {self.name}: step() must return 2 real numbers (volts), got {_kind(u)}"
            )
        if a.shape != (2,):
            raise ControllerError(
                f"controller {self.name}: step() returned shape {a.shape}, "
                "expected (2,) (front, back volts)"
            )
        u_out[0] = a[0]
        u_out[1] = a[1]

    def _copy_signals(
        self, signals: Callable[[], Mapping[str, Any]], t: float, sig: np.ndarray
    ) -> None:
        try:
            with USER_CODE:
                values = signals()
        except BaseException as exc:  # noqa: BLE001
            raise user_code_error(self.name, "signals()", exc, t) from None
        fast = self._fast
        if fast is not None:
            # the common case, each value checked by its type without a conversion: real
            # numbers, and float vectors (arrays or lists of real numbers) of the declared
            # lengths; anything else (a missing key too) goes to the checked path below,
            # which says what is wrong
            try:
                flat: list = []
                for key, size, vector in fast:
                    v = values[key]
                    if vector:
                        if type(v) is np.ndarray and v.dtype.kind in "fiu" and v.ndim == 1:
                            v = v.tolist()
                        elif type(v) is list:
                            for x in v:
                                if type(x) not in _REAL_TYPES:
                                    raise ValueError
                        else:
                            raise ValueError
                        if len(v) != size:
                            raise ValueError
                        flat += v
                    elif type(v) in _REAL_TYPES:
                        flat.append(v)
                    else:
                        raise ValueError
                sig[...] = flat
                return
            except Exception:  # noqa: BLE001 - the checked path below says what is wrong
                pass
        try:
            with USER_CODE:
                missing = [key for key, *_ in self.fields if key not in values]
        except BaseException as exc:  # noqa: BLE001 - a mapping of the user's own type
            raise user_code_error(self.name, "signals()", exc, t) from None
        if missing:
            raise ControllerError(
                f"controller {self.name}: signals() has no {missing[0]!r} "
                "(declared in signal_shapes)"
            )
        for key, off, size, shape in self.fields:
            v = _real_numbers(values[key])
            if v is None:
                raise ControllerError(
                    f"controller {self.name}: signal {key!r} is not "
                    f"real numbers (got {_kind(values[key])})"
                )
            if v.shape != shape:
                raise ControllerError(
                    f"controller {self.name}: signal {key!r} has shape {v.shape}, declared {shape}"
                )
            sig[off : off + size] = v.ravel()


#: what the plain loop copies without a check (bool is not among them: type(True) is bool)
_REAL_TYPES = (float, int, np.float64, np.float32, np.int64)


def _real_numbers(value: Any) -> np.ndarray | None:
    """``value`` as float64 if it holds real numbers only (ints, floats), else None:
    strings, booleans and complex numbers are refused, never converted (a complex
    number would lose its imaginary part, ``"1"`` would become 1.0)."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if a.dtype.kind in "iuf":
        return a.astype(np.float64, copy=False)
    if a.dtype.kind == "O":  # e.g. a list of Fractions or Decimals: each a real number
        import numbers

        if all(
            isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_) for v in a.ravel()
        ):
            try:
                return a.astype(np.float64)
            except (TypeError, ValueError):
                return None
    return None


def _kind(value: Any) -> str:
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        return type(value).__name__
    kinds = {
        "b": "booleans",
        "c": "complex numbers",
        "U": "strings",
        "S": "bytes",
        "O": "objects",
        "M": "datetimes",
        "m": "timedeltas",
        "V": "raw data",
    }
    return f"{type(value).__name__} of {kinds.get(a.dtype.kind, a.dtype.name)}"
