"""Calls into JSBSim's C++ from compiled code, through addresses known only at run time.

numba intrinsics (imported only where numba compiles: the JIT and the native module's
builder): each casts an integer address to a C function pointer and calls it with the C++
object's address as ``this`` (the x86-64/AArch64 ABI of a non-virtual member function).
The addresses are arguments, not constants of the compiled code, so the code can be cached on
disk and compiled ahead of time: :mod:`autopilot.world.cxx` finds them in each process.
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

_VOIDP = ir.IntType(8).as_pointer()


@intrinsic
def cxx_run(typingctx: Any, fn: Any, this: Any) -> Any:
    """``bool JSBSim::FGFDMExec::Run()`` at ``fn`` on the object at ``this``: 1 or 0."""
    sig = types.int64(types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fnty = ir.FunctionType(ir.IntType(8), [_VOIDP])
        ptr = builder.inttoptr(args[0], fnty.as_pointer())
        res = builder.call(ptr, [builder.inttoptr(args[1], _VOIDP)])
        return builder.zext(builder.trunc(res, ir.IntType(1)), ir.IntType(64))

    return sig, codegen


@intrinsic
def cxx_get(typingctx: Any, fn: Any, this: Any) -> Any:
    """``double SGPropertyNode::getDoubleValue() const`` at ``fn`` on the node at ``this``."""
    sig = types.float64(types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fnty = ir.FunctionType(ir.DoubleType(), [_VOIDP])
        ptr = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(ptr, [builder.inttoptr(args[1], _VOIDP)])

    return sig, codegen


@intrinsic
def cxx_set(typingctx: Any, fn: Any, this: Any, value: Any) -> Any:
    """``bool SGPropertyNode::setDoubleValue(double)`` at ``fn`` on the node at ``this``."""
    sig = types.int64(types.int64, types.int64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fnty = ir.FunctionType(ir.IntType(8), [_VOIDP, ir.DoubleType()])
        ptr = builder.inttoptr(args[0], fnty.as_pointer())
        res = builder.call(ptr, [builder.inttoptr(args[1], _VOIDP), args[2]])
        return builder.zext(builder.trunc(res, ir.IntType(1)), ir.IntType(64))

    return sig, codegen
