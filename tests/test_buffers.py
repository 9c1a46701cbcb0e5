"""FreshBuffers: each buffer new memory, as np.empty gives, and what the kernels see."""

from __future__ import annotations

import numba
import numpy as np

from vehiclesim.physics.buffers import FreshBuffers
from vehiclesim.physics.car_step import EXT_DTYPE
from vehiclesim.physics.road_kernels import RAY_DTYPE
from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.scenario import load_scenario


def test_every_buffer_is_new_memory_across_blocks() -> None:
    bufs = FreshBuffers(np.dtype([("a", "f8", (3,)), ("b", "f8")]), block=4)
    taken = [bufs.take() for _ in range(10)]  # two new blocks on the way
    for k, buf in enumerate(taken):
        buf["a"][:] = k
        buf["b"] = -k
    assert [float(b["b"]) for b in taken] == [-k for k in range(10)]
    assert all((b["a"] == k).all() for k, b in enumerate(taken))
    assert not any(np.shares_memory(x, y) for i, x in enumerate(taken) for y in taken[i + 1 :])


def test_a_buffer_is_what_np_empty_gives_to_the_compiled_kernels() -> None:
    for dtype, shape in ((EXT_DTYPE, ()), (RAY_DTYPE, (4,))):
        buf, ref = FreshBuffers(dtype, shape).take(), np.empty(shape, dtype)
        assert (buf.shape, buf.dtype) == (ref.shape, ref.dtype)
        assert isinstance(buf, np.ndarray) and buf.flags.c_contiguous and buf.flags.writeable
        assert numba.typeof(buf) == numba.typeof(ref)  # no second compiled signature


def test_states_kept_over_more_than_a_block_keep_their_values() -> None:
    """The physics' states are views of its buffers: one kept for 300 steps (a block is
    256) still holds what it held when it was returned."""
    sc = load_scenario("smoke")
    sim = PhysicsSim(sc, sc.seed)
    sim.settle()
    kept, copies = [], []
    for _ in range(300):
        s = sim.step()
        kept.append(s)
        copies.append((s.p_w.copy(), s.v_w.copy(), s.wheels.load.copy()))
    for _ in range(300):
        sim.step()
    for s, (p, v, load) in zip(kept, copies, strict=True):
        assert np.array_equal(s.p_w, p) and np.array_equal(s.v_w, v)
        assert np.array_equal(s.wheels.load, load)
    # the car moved: a buffer written twice would have shown it
    assert len({p.tobytes() for p, _, _ in copies}) == len(copies)
    sim.close()
