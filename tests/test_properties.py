"""Property-based: whatever the measurements, a command is finite and within the velocity limit."""

import numpy as np
from hypothesis import given, settings, strategies as st

from conftest import measurement
from vtfic.control import PRESET_OPTIONS, VTFICController, preset

values = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                   st.floats(min_value=-2000, max_value=3000))
samples = st.lists(st.tuples(values, values, values), min_size=1, max_size=40)


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(list(PRESET_OPTIONS)), seq=samples,
       speed=st.floats(min_value=0.0, max_value=5.0))
def test_commands_finite_and_limited(name, seq, speed):
    c = VTFICController(preset(name), (1,))
    slope = 0.1 if c.params.fdfe.slope.source == "oracle" else None   # the oracle reads the true slope
    c.reset(measurement([600.0], [-0.12], 0.0, speed, slope=slope))
    limit = c.params.impedance.velocity_limit
    for f, h, v in seq:
        cmd = c.step(measurement([f], [h], v, speed, slope=slope))
        for arr in (cmd.velocity, cmd.position, cmd.acceleration):
            assert np.all(np.isfinite(arr))
        assert np.all(np.abs(cmd.velocity) <= limit)
