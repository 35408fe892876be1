"""famsim's faster inliner (famsim._jit.install_fast_inliner) compiles the same code as numba's."""

from __future__ import annotations

import re

import pytest

from famsim import _jit

pytestmark = pytest.mark.skipif(not _jit.JIT_ENABLED, reason="compiles with numba")

# What differs between two compilations of the same function in one process: numba's
# counters in names (function identities, block labels, inlined variables' versions) and
# the padding and lengths that follow from them. Nothing else is rewritten.
_COUNTERS = (
    (r"\$\d+", "$N"),
    (r"B\d+v\d+", "BV"),
    (r"\bB\d+", "B"),
    (r"_v\d+_", "_v_"),
    (r"\[\d+ x i8\]", "[N x i8]"),
    (r" +;", " ;"),
)


def _llvm_ir(function, *args) -> tuple[str, object]:
    """``function``'s LLVM IR (counters normalised) compiled afresh, and its value at ``args``."""
    import numba

    dispatcher = numba.njit(cache=False, error_model="numpy")(function.py_func)
    value = dispatcher(*args)
    text = dispatcher.inspect_llvm(dispatcher.signatures[0])
    for pattern, replacement in _COUNTERS:
        text = re.sub(pattern, replacement, text)
    return text, value


def test_the_fast_inliner_gives_the_llvm_ir_of_numbas_own_on_a_nested_model_function():
    from famsim import plant
    from famsim.config import load_plant

    p = load_plant("pam-23mm-full").compiled()
    args = (2.5e5, 1.0, p, 0.3)
    # numba's stock inliner first, then the fast one (which famsim installs on import)
    assert _jit.install_fast_inliner(), "the numba source the fast inliner edits has changed"
    _jit.uninstall_fast_inliner()
    try:
        stock, stock_value = _llvm_ir(plant.valve_gain, *args)
    finally:
        assert _jit.install_fast_inliner()
    # twice: the second compilation reuses the callees' front-end IR kept by the first
    fast, fast_value = _llvm_ir(plant.valve_gain, *args)
    again, _ = _llvm_ir(plant.valve_gain, *args)
    assert len(stock) > 20_000  # a real, nested function: the valve models of both fluids, the supply
    assert fast == stock
    assert again == stock
    assert fast_value == stock_value


def test_the_inliner_edit_applies_to_exactly_one_place_of_numbas_source():
    import inspect
    import textwrap

    from numba.core import inline_closurecall

    assert _jit.install_fast_inliner()
    stock = _jit._STOCK_INLINER["inline_ir"]
    assert inline_closurecall.InlineWorker.inline_ir is not stock
    source = textwrap.dedent(inspect.getsource(stock))
    for edited in (_jit._PER_BLOCK_COPY, *_jit._SECOND_COPY):
        assert source.count(edited) == 1
