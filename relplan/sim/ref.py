"""References to NamedTuples of arrays for compiled code: one pointer in place of every array.

numba passes a NamedTuple to a compiled function as all of its leaves, each array as seven
machine words, and the entry point Python calls unboxes each array on its own: the tree
search's arguments (the tree, the wave, the relaxation's tables and scratch sets) are
~350 arrays, so every call between its compiled functions spelt out thousands of values,
and generating and optimising that code was most of a first run's compile (measured:
docs/planners.md, "Compile time, fourth pass"). A **ref** is a numba ``StructRef`` with
the same fields: compiled code reads ``ref.field`` as it reads ``tuple.field`` (the
functions are the same source for both), but a ref crosses a call as one pointer.

Two differences from numba's own structref (:mod:`numba.experimental.structref`):

* reading a field needs no reference counting: the search compiles with ``_nrt=False``
  (its code is smaller and faster without it) and numba's structref getattr insists on
  the runtime; here the payload's address is read from the MemInfo directly and the field
  is borrowed (the Python ref keeps the payload, and the payload its arrays, alive for
  the whole call);
* :func:`as_ref` makes a NamedTuple's fields that are NamedTuples of a registered class
  refs first, so no constructor unboxes more than a few dozen arrays (a constructor's
  compile grows faster than its arrays: 0.5 s of CPU at 12, 1.3 s at 60, 10 s at 200) and
  each NamedTuple type compiles one constructor (:func:`_construct`, cached).

Python keeps working on the NamedTuples (a ref shares their arrays); refs are made where
Python enters compiled code. A ref's fields are fixed once made: an array the Python side
replaces (a pool grown) needs a new ref.
"""

from __future__ import annotations

import sys
from typing import Any

from relplan.sim.jit import HAVE_NUMBA, njit

_REFS: dict[type, Any] = {}  # NamedTuple class -> its ref type class


def ref_class(nt_class: type) -> None:
    """Register NamedTuple class ``nt_class``: :func:`as_ref` then makes refs of it. Call at
    import time, once per class (its module's top level)."""
    if not HAVE_NUMBA or nt_class in _REFS:
        return
    # The ref's classes live in the NamedTuple's module, under its name + "RefType" and
    # "Ref": numba's cache pickles types by class reference, and unpickling the index of
    # :func:`_construct` (which holds every registered class's entry) then imports that
    # module, whose top level registers the class again (a name in this module would not
    # exist in a process that had not imported the NamedTuple's module yet).
    module = sys.modules[nt_class.__module__]
    name = nt_class.__name__ + "Ref"
    typeclass = type(name + "Type", (types.StructRef,), {"__module__": module.__name__})
    proxy = type(name, (structref.StructRefProxy,), {"__module__": module.__name__})
    setattr(module, typeclass.__name__, typeclass)
    setattr(module, proxy.__name__, proxy)
    _register(typeclass)
    structref.define_boxing(typeclass, proxy)
    _REFS[nt_class] = typeclass


def as_ref(value: Any, _made: dict[int, Any] | None = None) -> Any:
    """``value``, a NamedTuple of a registered class, as a ref (its fields of registered
    classes refs too, a field object shared between fields made once); other values as
    they are. Without numba: ``value``."""
    if not HAVE_NUMBA or type(value) not in _REFS:
        return value
    made = {} if _made is None else _made
    ref = made.get(id(value))
    if ref is None:
        fields = [as_ref(v, made) for v in value]
        ref = made[id(value)] = _construct(type(value)(*fields))
    return ref


if HAVE_NUMBA:
    from numba.core import cgutils, imputils, types
    from numba.core.datamodel import default_manager, models
    from numba.core.extending import (
        infer_getattr,
        lower_getattr_generic,
        lower_setattr_generic,
        overload,
    )
    from numba.core.runtime.nrtdynmod import _meminfo_struct_type
    from numba.core.typing.templates import AttributeTemplate
    from numba.experimental import structref

    def _payload(context: Any, builder: Any, typ: Any, val: Any) -> Any:
        """The payload of ref ``val`` as a struct proxy, its address read from the MemInfo
        without the runtime (the load NRT_MemInfo_data_fast does)."""
        ref = cgutils.create_struct_proxy(typ)(context, builder, value=val)
        mi = builder.bitcast(ref.meminfo, _meminfo_struct_type.as_pointer())
        data = builder.load(cgutils.gep(builder, mi, 0, 3))  # MemInfo.data
        data_type = typ.get_data_type()
        alloc = context.data_model_manager[data_type].get_value_type()
        data = builder.bitcast(data, alloc.as_pointer())
        return cgutils.create_struct_proxy(data_type)(context, builder, ref=data)

    def _register(typeclass: Any) -> None:
        """numba's ``structref.register`` with the getattr above; setattr as numba's (only
        :func:`_construct` sets fields, with the runtime)."""
        default_manager.register(typeclass, models.StructRefModel)

        @infer_getattr
        class _Attributes(AttributeTemplate):
            key = typeclass

            def generic_resolve(self, typ: Any, attr: str) -> Any:
                return typ.field_dict.get(attr)

        @lower_getattr_generic(typeclass)
        def _get(context: Any, builder: Any, typ: Any, val: Any, attr: str) -> Any:
            value = getattr(_payload(context, builder, typ, val), attr)
            return imputils.impl_ret_borrowed(context, builder, typ.field_dict[attr], value)

        @lower_setattr_generic(typeclass)
        def _set(context: Any, builder: Any, sig: Any, args: Any, attr: str) -> None:
            (ref_type, value_type), (ref, value) = sig.args, args
            payload = _payload(context, builder, ref_type, ref)
            field_type = ref_type.field_dict[attr]
            value = context.cast(builder, value, value_type, field_type)
            context.nrt.incref(builder, value_type, value)
            context.nrt.decref(builder, field_type, getattr(payload, attr))
            setattr(payload, attr, value)

    def _fill(nt):  # type: ignore[no-untyped-def]  # pragma: no cover - typed by the overload
        raise NotImplementedError

    @overload(_fill)
    def _fill_impl(nt):  # type: ignore[no-untyped-def]  # numba checks the names match _fill's
        """A new ref of the NamedTuple type ``nt``'s class with its fields."""
        typeclass = _REFS.get(getattr(nt, "instance_class", None))
        if typeclass is None:
            return None
        ref_type = typeclass(
            [(f, types.unliteral(t)) for f, t in zip(nt.fields, nt.types, strict=True)]
        )
        sets = "".join(f"    st.{f} = nt.{f}\n" for f in nt.fields)
        namespace: dict[str, Any] = {"new": structref.new, "ref_type": ref_type}
        exec(f"def impl(nt):\n    st = new(ref_type)\n{sets}    return st\n", namespace)
        return namespace["impl"]

    @njit(cache=True)
    def _construct(nt):  # pragma: no cover - compiled
        return _fill(nt)
