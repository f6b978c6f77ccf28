"""The kernels' packed parameters are generated from the pydantic models (vtfic.control.packing): every
scalar option gets a named slot, nothing is numbered by hand, and a new option is packed without code."""

from typing import Literal

import numpy as np
import pytest

from vtfic.control import ControllerParams, preset
from vtfic.control import compiled as core
from vtfic.control import redundancy as rd
from vtfic.control.packing import Derived, Layout, leaves, slot_name
from vtfic.validation import Params, field


def _get(params, path):
    for key in path.split("."):
        params = getattr(params, key)
    return params


@pytest.mark.parametrize("name", ["vtfic", "recommended", "lqr-preview", "vtfic-paper"])
def test_every_scalar_option_of_the_controller_is_in_its_slot(name):
    p = preset(name)
    f, i = core.pack(p, 6)
    checked = 0
    for path, kind, ann in leaves(ControllerParams, skip=("redundancy", "envelope", "attitude.lqr")):
        value = _get(p, path)
        if kind == "float":
            got = f[core.FP[slot_name(path)]]
            assert (np.isnan(got) and value is None) or got == value, path
        elif kind == "literal":
            assert i[core.IP[slot_name(path)]] == ann.__args__.index(value), path
        else:
            assert i[core.IP[slot_name(path)]] == value, path
        checked += 1
    assert checked > 80
    assert f[core.FP.FDFE_DOB_OMEGA] == p.fdfe.dob.omega   # a slot as the kernels name it


def test_a_new_option_is_packed_without_code_and_its_literal_has_named_codes():
    class Inner(Params):
        gain: float = field(2.0)
        window: float | None = field(None)
        mode: Literal["off", "slow-fast"] = field("slow-fast")

    class Outer(Params):
        inner: Inner = Inner()
        count: int = field(3)
        on: bool = field(True)

    layout = Layout("Test", Outer, derived=(Derived("TWICE", lambda p, ctx: 2 * p.inner.gain * ctx, 2),))
    f, i = layout.pack(Outer(), 10)
    assert f[layout.F.INNER_GAIN] == 2.0 and np.isnan(f[layout.F.INNER_WINDOW])
    assert list(f[layout.F.TWICE:layout.F.TWICE + 2]) == [40.0, 40.0]
    assert i[layout.I.INNER_MODE] == layout.codes("inner.mode").SLOW_FAST == 1
    assert i[layout.I.COUNT] == 3 and i[layout.I.ON] == 1
    assert layout.sizes == (4, 3)
    with pytest.raises(ValueError, match="INNER_GAIN"):
        Layout("Clash", Outer, derived=(Derived("INNER_GAIN", lambda p, ctx: 0.0),))


def test_the_offsets_are_distinct_and_fill_each_vector():
    for layout in (core.LAYOUT, rd.LAYOUT):
        for enum_, size in ((layout.F, layout.sizes[0]), (layout.I, layout.sizes[1])):
            starts = sorted(int(m) for m in enum_)
            assert len(set(starts)) == len(starts)
            assert not starts or starts[-1] < size
    f, _ = core.pack(preset("vtfic"), 6)
    np.testing.assert_array_equal(f[core.FP.MONITOR:], rd.pack(preset("vtfic"), 6))
    assert rd.pack(preset("vtfic"), 1)[rd.RP.ENABLED] == 0.0   # the monitor needs six legs
