"""The ``jit`` decorator used by every compiled kernel in ``posttraj.core``.

numba's on-disk cache keys a function on its own file only, so a cached caller
keeps calling an old version of a callee that was edited in another file.  We
therefore point numba's cache at a folder named after a hash of *all* core
sources: editing any kernel starts a fresh cache, and an unchanged tree reuses
its cache from process to process (cold compile ~ seconds, warm ~ 0.3 s).

``NUMBA_DISABLE_JIT=1`` runs everything as plain Python (for coverage).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from posttraj.cachedir import cache_base


def _source_hash() -> str:
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _cache_dir() -> str:
    return os.path.join(cache_base(), _source_hash())


if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = _cache_dir()

import numba  # noqa: E402

if (
    getattr(numba.config, "CACHE_DIR", None) != os.environ["NUMBA_CACHE_DIR"]
):  # numba imported earlier
    numba.config.reload_config()


def jit(func):
    """``numba.njit(cache=True, fastmath=False)``: same bits on every run."""
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(func)


def jit_inline(func):
    """:func:`jit`, the function inlined into its compiled callers (numba's
    ``inline="always"``: no call, no copy of a NamedTuple argument).

    A compiled call passes its arguments flattened: ``RHSParams`` (18 arrays of 7-11
    words each and ~30 scalars) is ~190 words written and read per call.  The functions
    called on every step or every right-hand-side evaluation that take it, or many
    arrays, are inlined (60 s of paper case 2: 0.105 s -> 0.072 s, the same bits);
    large functions with several call sites (``rhs_into``, ``solve_ep_into``,
    ``_record``) are not: each inlined copy is compiled again."""
    return numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")(func)


def cache_dir() -> str:
    """The folder of numba's on-disk cache for this version of the core sources."""
    return os.environ["NUMBA_CACHE_DIR"]


def cache_is_warm() -> bool:
    """True if this version of the kernels was compiled before (its cache has entries)."""
    try:
        return any(name.endswith(".nbi") for _, _, files in os.walk(cache_dir()) for name in files)
    except OSError:
        return False


def _borrow_value(context, builder, ty, val):
    from llvmlite import ir
    from numba.core import types

    if isinstance(ty, types.Array):
        ary = context.make_array(ty)(context, builder, value=val)
        ary.meminfo = ir.Constant(ary.meminfo.type, None)
        return ary._getvalue()
    if isinstance(ty, types.BaseTuple):
        items = [
            _borrow_value(context, builder, t, builder.extract_value(val, i))
            for i, t in enumerate(ty.types)
        ]
        return context.make_tuple(builder, ty, items)
    return val


def _borrowed_typer(typingctx, value):
    from numba.core import types

    def codegen(context, builder, signature, args):
        return _borrow_value(context, builder, signature.args[0], args[0])

    if isinstance(value, types.Array | types.BaseTuple):
        return value(value), codegen
    return None


class _IdentityInPython(numba.core.extending._Intrinsic):  # type: ignore[misc]
    """An intrinsic that plain Python calls as the identity (numba's raises): kernels
    then also run as Python (``NUMBA_DISABLE_JIT=1``, a kernel's ``py_func``)."""

    def __call__(self, x):
        return x


borrowed = _IdentityInPython("borrowed", _borrowed_typer)
borrowed._register()
borrowed.__doc__ = """``borrowed(x)``: x (an array, or a tuple / NamedTuple of arrays and scalars)
with every array's reference-count pointer (meminfo) set to null, inside a kernel.

numba updates an array's reference count, an atomic add, each time the array is bound
to a variable: every call of a function taking a NamedTuple of 15 arrays costs 30
atomic operations (~200 ns; most of a right-hand-side evaluation's time went there).
A borrowed array skips them (numba tests the pointer for null first).  Valid only while
the caller keeps the original alive: use it on a kernel's arguments (the caller holds
them for the whole call), never on an array made inside the kernel or returned from it,
unless a variable keeps that array alive until every return (numba frees a local array
after its last use; ``core.integrate.run_phase`` passes its buffers to each return).
In plain Python it is the identity (reference counts are then Python's own).
"""


def _shaped_typer(typingctx, flat, start, shape):
    from numba.core import types

    if not (
        isinstance(flat, types.Array)
        and flat.ndim == 1
        and flat.layout == "C"
        and isinstance(start, types.Integer)
        and isinstance(shape, types.UniTuple)
        and isinstance(shape.dtype, types.Integer)
    ):
        return None
    retty = types.Array(flat.dtype, shape.count, "C")

    def codegen(context, builder, signature, args):
        from numba.core import cgutils
        from numba.core.imputils import impl_ret_borrowed
        from numba.np.arrayobj import populate_array

        flat_ty, start_ty, shape_ty = signature.args
        flat_v, start_v, shape_v = args
        intp = types.intp
        src = context.make_array(flat_ty)(context, builder, value=flat_v)
        dst = context.make_array(retty)(context, builder)
        itemsize = context.get_constant(
            intp, context.get_abi_sizeof(context.get_data_type(flat_ty.dtype))
        )
        dims = [
            context.cast(builder, builder.extract_value(shape_v, i), shape_ty.dtype, intp)
            for i in range(shape_ty.count)
        ]
        strides = [itemsize]
        for d in reversed(dims[1:]):
            strides.insert(0, builder.mul(strides[0], d))
        offset = context.cast(builder, start_v, start_ty, intp)
        populate_array(
            dst,
            data=builder.gep(src.data, [offset]),
            shape=cgutils.pack_array(builder, dims),
            strides=cgutils.pack_array(builder, strides),
            itemsize=itemsize,
            meminfo=src.meminfo,
        )
        return impl_ret_borrowed(context, builder, retty, dst._getvalue())

    return retty(flat, start, shape), codegen


class _ShapedInPython(numba.core.extending._Intrinsic):  # type: ignore[misc]
    """``shaped`` as plain Python: the reshaped slice."""

    def __call__(self, flat, start, shape):
        size = 1
        for d in shape:
            size *= d
        return flat[start : start + size].reshape(shape)


shaped = _ShapedInPython("shaped", _shaped_typer)
shaped._register()
shaped.__doc__ = """``shaped(flat, start, shape)``: the C-contiguous array of ``shape`` (a tuple of
ints) whose elements are ``flat[start : start + prod(shape)]`` (``flat`` a 1-d C-contiguous
array), sharing its memory: ``flat[start:...].reshape(shape)`` without numba's reshape, a
call into its C runtime (~18 ns) for every reshape.  The caller guarantees the slice lies
inside ``flat`` (no check); the view holds ``flat``'s memory as a slice would (none if
``flat`` is borrowed)."""
