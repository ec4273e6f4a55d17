"""Loads for the neighbour loops: dense, unchecked, and 16 bytes at a time where it counts.

A Warp array read ``a[j]`` supports negative indices and strided views, so each one costs
a wrap-around test and a 64-bit multiply by the array's stride, and a vec3 is read as
three 4-byte loads (Warp's vec4 is only 4-byte aligned, so its loads stay scalar too).
In a neighbour loop, which reads the list entry and two or three arrays per neighbour,
that addressing is a good part of the instructions. These functions read dense arrays
(whole allocations, as every array of the SPH state is) with int offsets and no checks:

- ``list_entry`` and ``store_list_entry``: the k-th neighbour of particle i in a
  neighbour-major list (a 32-bit offset, so the solver refuses more than
  ``neighbours.MAX_PARTICLES`` fluid particles);
- ``load_float`` and ``load_vec3``: one element;
- ``padded`` and ``store_vector``: the write side, (u, 0) into a vec4 array (or u into a
  vec3 one);
- ``load_vec4`` and ``load_xyz``: a vec4 (or its first three components) in one 16-byte
  load through the read-only cache, for what every sum gathers, which the state keeps
  padded to vec4: the positions (particles.Fluid.xp), the boundary samples with their
  volumes (boundary.BoundarySamples.xv) and the solves' trial velocities
  (pressure.PressureSolver.trial). No kernel writes an array that it reads this way.

The CPU runs the same C++ (but for the 16-byte load, which reads the same four floats),
so results do not change. On the GPU the passes execute fewer instructions than with
Warp's indexing (docs/sph_solver.md, "Dense gathers").
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func_native("return a.data[k * a.shape[1] + i];")
def list_entry(a: wp.array2d(dtype=int), k: int, i: int) -> int: ...


@wp.func_native("return a.data[j];")
def load_float(a: wp.array(dtype=float), j: int) -> float: ...


@wp.func_native("return a.data[j];")
def load_vec3(a: wp.array(dtype=wp.vec3), j: int) -> wp.vec3: ...


@wp.func_native(
    """
#if defined(__CUDA_ARCH__)
    const float4 q = __ldg(reinterpret_cast<const float4*>(a.data) + j);
    return wp::vec4f(q.x, q.y, q.z, q.w);
#else
    return a.data[j];
#endif
"""
)
def load_vec4(a: wp.array(dtype=wp.vec4), j: int) -> wp.vec4: ...


@wp.func
def load_xyz(a: wp.array(dtype=wp.vec4), j: int):
    """The first three components of a[j], in one load."""
    q = load_vec4(a, j)
    return wp.vec3(q[0], q[1], q[2])


@wp.func
def padded(u: wp.vec3):
    """u as the vec4 (u, 0) that ``load_xyz`` reads back."""
    return wp.vec4(u[0], u[1], u[2], 0.0)


@wp.func
def store_vector(a: wp.array(dtype=wp.vec3), i: int, u: wp.vec3):
    """a[i] = u, for a kernel that writes either layout."""
    a[i] = u


@wp.func
def store_vector(a: wp.array(dtype=wp.vec4), i: int, u: wp.vec3):
    """a[i] = (u, 0)."""
    a[i] = padded(u)


@wp.func_native("a.data[k * a.shape[1] + i] = value;")
def store_list_entry(a: wp.array2d(dtype=int), k: int, i: int, value: int): ...
