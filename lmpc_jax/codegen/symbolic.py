"""A symbolic array namespace: the controller's array-API code run on expression graphs.

`Sym` is one scalar expression (a node of a DAG: an input leaf, a constant, or an
operation on other nodes), with Python's arithmetic, comparison and logic operators
overloaded. Arrays of them are `SymArray`s (numpy object arrays), so indexing, slicing,
stacking and broadcasting are numpy's own. `XP` is a module-like namespace with the
functions the controller calls (`where`, `clip`, `sin`, `arctan2`, `stack`, ...);
`lmpc_jax._xp.namespace` returns it when it is handed a symbolic array, so tracing
`control.control_step` with symbolic inputs gives the expression of every output in
terms of the inputs (`lmpc_jax.codegen.emit_c` turns that into C).

Operations on constants only are evaluated at once by numpy / Python (the same doubles
the numpy controller computes); nothing is simplified algebraically, so the emitted C
evaluates the numpy controller's operations in the numpy controller's order. Python
control flow on a traced value (`if x > 0:`) raises `TracingError`: write it with
`xp.where`.
"""

from __future__ import annotations

import functools
import math
import operator

import numpy as np


class TracingError(TypeError):
    """The controller did something the tracer cannot turn into straight-line C."""


DOUBLE = "d"
BOOL = "b"

#: ops of one argument and their numpy twin (for constants)
UNARY = {
    "neg": operator.neg,
    "not": np.logical_not,
    "abs": np.abs,
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "asin": np.arcsin,
    "acos": np.arccos,
    "atan": np.arctan,
    "sinh": np.sinh,
    "cosh": np.cosh,
    "tanh": np.tanh,
    "exp": np.exp,
    "log": np.log,
    "sqrt": np.sqrt,
    "floor": np.floor,
    "ceil": np.ceil,
    "rint": np.rint,
    "isfinite": np.isfinite,
    "isnan": np.isnan,
    "sign": np.sign,
    "to_double": lambda x: np.float64(x),
}
BINARY = {
    "add": np.add,
    "sub": np.subtract,
    "mul": np.multiply,
    "div": np.true_divide,
    "mod": np.remainder,
    "pow": np.power,
    "atan2": np.arctan2,
    "min": np.minimum,
    "max": np.maximum,
    "lt": np.less,
    "le": np.less_equal,
    "gt": np.greater,
    "ge": np.greater_equal,
    "eq": np.equal,
    "ne": np.not_equal,
    "and": np.logical_and,
    "or": np.logical_or,
}
_BOOL_OUT = {"lt", "le", "gt", "ge", "eq", "ne", "and", "or", "not", "isfinite", "isnan"}


def _is_sym(x) -> bool:
    return isinstance(x, Sym)


def _scalar_const(x):
    """A constant operand as a Python float or bool (numpy scalars unwrapped)."""
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, float, np.integer, np.floating)):
        return float(x)
    raise TracingError(f"cannot trace an operation on {type(x).__name__} {x!r}")


class Sym:
    """One scalar expression: op, args (Syms or Python constants), dtype ('d' or 'b').

    Leaves have op "leaf" and args (group, name, index): an input of the generated
    function (group: which struct; index: a tuple into the field).
    """

    __slots__ = ("op", "args", "dtype", "__weakref__")
    # numpy arrays and scalars defer to our reflected operators
    __array_ufunc__ = None
    __array_priority__ = 1000

    def __init__(self, op: str, args: tuple, dtype: str = DOUBLE):
        self.op, self.args, self.dtype = op, args, dtype

    def __repr__(self) -> str:
        if self.op == "leaf":
            g, name, idx = self.args
            return f"{g}.{name}{list(idx) if idx else ''}"
        return f"{self.op}({', '.join(map(repr, self.args))})"

    def __bool__(self):
        raise TracingError(
            "Python control flow on a traced value (if/and/or/while on an array of the "
            "controller): write it with xp.where so that it can be generated as C"
        )

    def __float__(self):
        raise TracingError("float() of a traced value: keep it an array expression")

    __int__ = __index__ = __float__

    def __hash__(self):
        return id(self)

    # a scalar behaves as a 0-d array where the controller indexes it (x[..., None])
    ndim = 0
    shape = ()
    size = 1

    def __getitem__(self, idx):
        return as_sym_array(self)[idx]

    def astype(self, dtype, copy=True):
        return _out(np.asarray(as_sym_array(self).astype(dtype), dtype=object))

    def reshape(self, *shape):
        return as_sym_array(self).reshape(*shape)

    # -- arithmetic ----------------------------------------------------------------------
    def _bin(self, other, op, reflected=False):
        if isinstance(other, np.ndarray):
            a = as_sym_array(self)
            return BINARY[op](other, a) if reflected else BINARY[op](a, other)
        if not _is_sym(other):
            other = _scalar_const(other)
        a, b = (other, self) if reflected else (self, other)
        return binary(op, a, b)

    def __add__(self, o):
        return self._bin(o, "add")

    def __radd__(self, o):
        return self._bin(o, "add", True)

    def __sub__(self, o):
        return self._bin(o, "sub")

    def __rsub__(self, o):
        return self._bin(o, "sub", True)

    def __mul__(self, o):
        return self._bin(o, "mul")

    def __rmul__(self, o):
        return self._bin(o, "mul", True)

    def __truediv__(self, o):
        return self._bin(o, "div")

    def __rtruediv__(self, o):
        return self._bin(o, "div", True)

    def __mod__(self, o):
        return self._bin(o, "mod")

    def __rmod__(self, o):
        return self._bin(o, "mod", True)

    def __pow__(self, o):
        return self._bin(o, "pow")

    def __rpow__(self, o):
        return self._bin(o, "pow", True)

    def __lt__(self, o):
        return self._bin(o, "lt")

    def __le__(self, o):
        return self._bin(o, "le")

    def __gt__(self, o):
        return self._bin(o, "gt")

    def __ge__(self, o):
        return self._bin(o, "ge")

    def __eq__(self, o):
        return self._bin(o, "eq")

    def __ne__(self, o):
        return self._bin(o, "ne")

    def __and__(self, o):
        return self._bin(o, "and")

    def __rand__(self, o):
        return self._bin(o, "and", True)

    def __or__(self, o):
        return self._bin(o, "or")

    def __ror__(self, o):
        return self._bin(o, "or", True)

    def __neg__(self):
        return unary("neg", self)

    def __pos__(self):
        return self

    def __invert__(self):
        if self.dtype != BOOL:
            raise TracingError("~ of a non-boolean traced value (bitwise ops are not traced)")
        return unary("not", self)

    def __abs__(self):
        return unary("abs", self)


def _dtype(x) -> str:
    if _is_sym(x):
        return x.dtype
    return BOOL if isinstance(x, bool) else DOUBLE


def unary(op: str, a):
    """op(a): evaluated for a constant, a node for a Sym."""
    if not _is_sym(a):
        v = UNARY[op](_scalar_const(a))
        return bool(v) if op in _BOOL_OUT else float(v)
    if op == "neg" and a.dtype == BOOL:
        raise TracingError("negation of a boolean traced value")
    dtype = BOOL if op in _BOOL_OUT else DOUBLE
    if op == "not" and a.op == "not":  # ~~x is x exactly
        return a.args[0]
    if op in ("isfinite", "isnan") and a.dtype == BOOL:
        return op == "isfinite"
    return Sym(op, (a,), dtype)


def binary(op: str, a, b):
    """op(a, b): evaluated for constants, a node when either is a Sym."""
    if not (_is_sym(a) or _is_sym(b)):
        v = BINARY[op](_scalar_const(a), _scalar_const(b))
        return bool(v) if op in _BOOL_OUT or isinstance(v, (bool, np.bool_)) else float(v)
    if op in ("and", "or"):
        if BOOL not in (_dtype(a), _dtype(b)) or _dtype(a) != _dtype(b):
            raise TracingError(f"{op} of non-boolean traced values (bitwise ops are not traced)")
        return Sym(op, (a, b), BOOL)
    if op == "pow" and not _is_sym(b) and b == 2.0:
        return Sym("mul", (a, a))  # numpy evaluates x ** 2 as x * x
    if op in ("add", "sub") and _dtype(a) == BOOL and _dtype(b) == BOOL:
        raise TracingError(f"{op} of two boolean traced values")
    return Sym(op, (a, b), BOOL if op in _BOOL_OUT else DOUBLE)


def where_scalar(c, a, b):
    if not _is_sym(c):
        return a if _scalar_const(c) else b
    da, db = _dtype(a), _dtype(b)
    dtype = BOOL if da == db == BOOL else DOUBLE
    if not _is_sym(a):
        a = _scalar_const(a)
    if not _is_sym(b):
        b = _scalar_const(b)
    return Sym("where", (c, a, b), dtype)


# -- arrays ------------------------------------------------------------------------------
class SymArray(np.ndarray):
    """A numpy object array of Syms and constants, with traced comparisons (numpy's own
    comparisons of object arrays would ask each element for a bool)."""

    __array_priority__ = 1000

    def _cmp(self, other, fn):
        out = fn(np.asarray(self), _plain(other), dtype=object)
        return _wrap(out)

    def __lt__(self, o):
        return self._cmp(o, np.less)

    def __le__(self, o):
        return self._cmp(o, np.less_equal)

    def __gt__(self, o):
        return self._cmp(o, np.greater)

    def __ge__(self, o):
        return self._cmp(o, np.greater_equal)

    def __eq__(self, o):
        return self._cmp(o, np.equal)

    def __ne__(self, o):
        return self._cmp(o, np.not_equal)

    __hash__ = None

    def __bool__(self):
        raise TracingError(
            "Python control flow on a traced array: write it with xp.where so that it can "
            "be generated as C"
        )

    # array methods that numpy would evaluate with object comparisons
    def max(self, axis=None, keepdims=False):
        return XP.max(self, axis, keepdims)

    def min(self, axis=None, keepdims=False):
        return XP.min(self, axis, keepdims)

    def all(self, axis=None, keepdims=False):
        return XP.all(self, axis, keepdims)

    def any(self, axis=None, keepdims=False):
        return XP.any(self, axis, keepdims)

    def sum(self, axis=None, keepdims=False):
        return XP.sum(self, axis, keepdims)

    def clip(self, lo, hi):
        return XP.clip(self, lo, hi)

    def astype(self, dtype, copy=True):
        if np.dtype(dtype) == np.bool_:
            return _map(lambda x: x if _dtype(x) == BOOL else binary("ne", x, 0.0), self)
        # object: the dtype of another symbolic array (`asarray(c, dtype=x.dtype)`), whose
        # elements are doubles wherever the controller converts with it
        if np.dtype(dtype).kind in "fO":
            return _map(lambda x: unary("to_double", x) if _dtype(x) == BOOL else x, self)
        raise TracingError(f"astype({dtype}) is not traced")


def _plain(x):
    return np.asarray(x) if isinstance(x, SymArray) else x


def _wrap(x):
    """A result as a SymArray (object arrays), a Sym or constant (scalars) as is."""
    if isinstance(x, np.ndarray):
        if x.dtype == object:
            return x.view(SymArray)
        return x
    return x


def as_sym_array(x) -> SymArray:
    """Any value (Sym, constant, array) as an object SymArray."""
    if isinstance(x, SymArray):
        return x
    a = np.empty(np.shape(x), dtype=object)
    if isinstance(x, np.ndarray):
        for idx in np.ndindex(x.shape):
            v = x[idx]
            a[idx] = v if _is_sym(v) else _scalar_const(v)
    else:
        a[()] = x if _is_sym(x) else _scalar_const(x)
    return a.view(SymArray)


def is_symbolic(x) -> bool:
    return isinstance(x, (SymArray, Sym))


def _out(a: np.ndarray):
    """An object array of results: SymArray if any is a Sym; numpy constants otherwise
    (bool or float64), a scalar for 0-d."""
    flat = list(a.ravel())
    if any(_is_sym(v) for v in flat):
        if a.ndim == 0:
            return a[()]
        return a.view(SymArray)
    if all(isinstance(v, bool) for v in flat) and flat:
        c = np.asarray(a.tolist(), dtype=bool).reshape(a.shape)
    else:
        c = np.asarray(a.tolist(), dtype=np.float64).reshape(a.shape)
    return c[()] if c.ndim == 0 else c


def _map(fn, *arrays):
    """fn elementwise over the broadcast arrays."""
    objs = [np.asarray(x, dtype=object) if isinstance(x, np.ndarray) else x for x in arrays]
    shape = np.broadcast_shapes(*(np.shape(x) for x in objs))
    bs = [np.broadcast_to(np.asarray(x, dtype=object), shape) for x in objs]
    out = np.empty(shape, dtype=object)
    for idx in np.ndindex(shape):
        out[idx] = fn(*(b[idx] for b in bs))
    return _out(out)


def _elem(v):
    """Element of an object array: Sym as is, numpy scalars as Python constants."""
    return v if _is_sym(v) else _scalar_const(v)


def _unary_fn(op):
    np_fn = UNARY[op]

    def fn(x, *args, **kwargs):
        if args or kwargs:
            raise TracingError(f"xp.{op}: extra arguments are not traced")
        if not is_symbolic(x) and not (isinstance(x, np.ndarray) and x.dtype == object):
            return np_fn(x)
        return _map(lambda v: unary(op, _elem(v)), x)

    fn.__name__ = op
    return fn


def _binary_fn(op):
    np_fn = BINARY[op]

    def fn(a, b, *args, **kwargs):
        if args or kwargs:
            raise TracingError(f"xp.{op}: extra arguments are not traced")
        if not (is_symbolic(a) or is_symbolic(b)):
            return np_fn(a, b)
        return _map(lambda x, y: binary(op, _elem(x), _elem(y)), a, b)

    return fn


def _reduce(op, a, axis=None, keepdims=False):
    a = as_sym_array(a) if not isinstance(a, np.ndarray) else a
    if not is_symbolic(a):
        fn = {"and": np.all, "or": np.any, "add": np.sum, "max": np.max, "min": np.min}[op]
        return fn(a, axis=axis, keepdims=keepdims)
    a = np.asarray(a, dtype=object)
    if axis is None:
        a = a.reshape(-1)
        axis = 0
    axes = (axis,) if isinstance(axis, int) else tuple(axis)
    axes = tuple(ax % a.ndim for ax in axes)
    moved = np.moveaxis(a, axes, tuple(range(-len(axes), 0)))
    lead = moved.shape[: moved.ndim - len(axes)]
    moved = moved.reshape(lead + (-1,))
    out = np.empty(lead, dtype=object)
    for idx in np.ndindex(lead):
        out[idx] = functools.reduce(lambda x, y: binary(op, _elem(x), _elem(y)), list(moved[idx]))
    res = _out(out)
    if keepdims:
        shape = list(a.shape)
        for ax in axes:
            shape[ax] = 1
        res = _wrap(np.reshape(np.asarray(res, dtype=object), shape))
    return res


def _clip_scalar(x, lo, hi):
    # numpy's clip is minimum(maximum(x, lo), hi)
    return binary("min", binary("max", x, lo), hi)


class _Namespace:
    """The array API subset the controller uses, on symbolic arrays (`namespace()`)."""

    __name__ = "lmpc_jax.codegen.symbolic"
    pi = math.pi
    e = math.e
    inf = math.inf
    nan = math.nan
    newaxis = None
    float64 = np.float64
    float32 = np.float64  # the generated C computes in double
    bool_ = np.bool_
    int32 = np.int32

    def __init__(self):
        for op in (
            "abs",
            "sin",
            "cos",
            "tan",
            "sinh",
            "cosh",
            "tanh",
            "exp",
            "log",
            "sqrt",
            "floor",
            "ceil",
            "rint",
            "isfinite",
            "isnan",
            "sign",
        ):
            setattr(self, op, _unary_fn(op))
        self.arcsin = _unary_fn("asin")
        self.arccos = _unary_fn("acos")
        self.arctan = _unary_fn("atan")
        self.round = self.rint  # numpy rounds half to even, as C's rint
        self.absolute = self.abs
        self.logical_not = _unary_fn("not")
        for name, op in (
            ("arctan2", "atan2"),
            ("minimum", "min"),
            ("maximum", "max"),
            ("mod", "mod"),
            ("remainder", "mod"),
            ("power", "pow"),
            ("add", "add"),
            ("subtract", "sub"),
            ("multiply", "mul"),
            ("divide", "div"),
            ("true_divide", "div"),
            ("less", "lt"),
            ("less_equal", "le"),
            ("greater", "gt"),
            ("greater_equal", "ge"),
            ("equal", "eq"),
            ("not_equal", "ne"),
            ("logical_and", "and"),
            ("logical_or", "or"),
        ):
            setattr(self, name, _binary_fn(op))

    def __getattr__(self, name):
        raise TracingError(
            f"xp.{name} is not supported by the C tracer (lmpc_jax.codegen.symbolic): "
            "add it there or write the controller with the functions it has"
        )

    # -- construction ------------------------------------------------------------------
    def asarray(self, x, dtype=None, copy=None):
        if is_symbolic(x) or (
            isinstance(x, (list, tuple)) and any(is_symbolic(v) for v in _flatten(x))
        ):
            a = (
                as_sym_array(x)
                if not isinstance(x, (list, tuple))
                else self.stack([self.asarray(v) for v in x])
            )
            if dtype is not None:
                a = as_sym_array(a).astype(dtype)
            return a
        return np.asarray(x, dtype=dtype)

    array = asarray

    def zeros_like(self, x, dtype=None):
        return np.zeros(np.shape(x), dtype=dtype or np.float64)

    def ones_like(self, x, dtype=None):
        return np.ones(np.shape(x), dtype=dtype or np.float64)

    def full_like(self, x, value, dtype=None):
        if is_symbolic(value):
            return _map(lambda _, v: v, as_sym_array(x), value)
        return np.full(np.shape(x), value, dtype=dtype or np.float64)

    def zeros(self, shape, dtype=None):
        return np.zeros(shape, dtype=dtype or np.float64)

    def ones(self, shape, dtype=None):
        return np.ones(shape, dtype=dtype or np.float64)

    def full(self, shape, value, dtype=None):
        if is_symbolic(value):
            return _map(lambda v: v, np.broadcast_to(as_sym_array(value), shape))
        return np.full(shape, value, dtype=dtype or np.float64)

    def shape(self, x):
        return np.shape(x)

    # -- elementwise -------------------------------------------------------------------
    def where(self, c, a, b):
        if not (is_symbolic(c) or is_symbolic(a) or is_symbolic(b)):
            return np.where(c, a, b)
        return _map(lambda cc, x, y: where_scalar(_elem(cc), _elem(x), _elem(y)), c, a, b)

    def clip(self, x, lo, hi):
        if not (is_symbolic(x) or is_symbolic(lo) or is_symbolic(hi)):
            return np.clip(x, lo, hi)
        return _map(lambda v, a, b: _clip_scalar(_elem(v), _elem(a), _elem(b)), x, lo, hi)

    def square(self, x):
        return self.multiply(x, x)

    def hypot(self, a, b):
        return self.sqrt(a * a + b * b)

    # -- shape -------------------------------------------------------------------------
    def stack(self, arrays, axis=0):
        objs = [np.asarray(as_sym_array(a), dtype=object) for a in arrays]
        return _out(np.stack(objs, axis=axis))

    def concatenate(self, arrays, axis=0):
        objs = [np.asarray(as_sym_array(a), dtype=object) for a in arrays]
        return _out(np.concatenate(objs, axis=axis))

    def reshape(self, x, shape):
        return _wrap(np.reshape(x, shape))

    def broadcast_to(self, x, shape):
        return _out(np.array(np.broadcast_to(np.asarray(as_sym_array(x)), shape)))

    def expand_dims(self, x, axis):
        return _wrap(np.expand_dims(x, axis))

    def moveaxis(self, x, a, b):
        return _wrap(np.moveaxis(x, a, b))

    def transpose(self, x, axes=None):
        return _wrap(np.transpose(x, axes))

    def repeat(self, x, n, axis=None):
        return _out(np.repeat(np.asarray(as_sym_array(x)), n, axis=axis))

    # -- reductions --------------------------------------------------------------------
    def all(self, a, axis=None, keepdims=False):
        return _reduce("and", a, axis, keepdims)

    def any(self, a, axis=None, keepdims=False):
        return _reduce("or", a, axis, keepdims)

    def sum(self, a, axis=None, keepdims=False):
        return _reduce("add", a, axis, keepdims)

    def max(self, a, axis=None, keepdims=False):
        return _reduce("max", a, axis, keepdims)

    def min(self, a, axis=None, keepdims=False):
        return _reduce("min", a, axis, keepdims)

    amax, amin = max, min

    def mean(self, a, axis=None, keepdims=False):
        n = np.size(a) if axis is None else np.prod([np.shape(a)[ax] for ax in np.atleast_1d(axis)])
        return self.sum(a, axis, keepdims) / float(n)

    def matmul(self, a, b):
        return _wrap(np.matmul(np.asarray(a, dtype=object), np.asarray(b, dtype=object)))

    def dot(self, a, b):
        return self.matmul(a, b)

    def einsum(self, *args, **kwargs):
        raise TracingError("xp.einsum is not traced: write the product with @ or sums")


def _flatten(x):
    if isinstance(x, (list, tuple)):
        for v in x:
            yield from _flatten(v)
    else:
        yield x


XP = _Namespace()


def leaves(group: str, name: str, shape, dtype: str = DOUBLE):
    """Input leaves (group, name, index) of the given shape: a SymArray (a Sym for ())."""
    shape = tuple(shape)
    a = np.empty(shape, dtype=object)
    for idx in np.ndindex(shape):
        a[idx] = Sym("leaf", (group, name, tuple(int(i) for i in idx)), dtype)
    return a[()] if shape == () else a.view(SymArray)
