"""The per-kernel profile of ``gridwaves bench --profile``: Warp's timing results aggregated
per kernel with byte estimates (fake results: activity timing needs a CUDA device), the
byte estimate of a launch's arrays, and the recorder's wrapping of ``wp.launch``."""

import contextlib
import json
from types import SimpleNamespace

import pytest
import warp as wp

from gridwaves.errors import UserError
from gridwaves.profiling import LaunchRecorder, aggregate, format_profile, launch_bytes, profile_steps, require_cuda


def activity(name, flag, ms):
    return SimpleNamespace(name=name, filter=flag, elapsed=ms)


class FakeGraph:
    """Stands in for a wp.Graph: the recorder keys graphs by object."""


def two_steps():
    """Warp's results of two steps: a big kernel, a small one launched three times a step
    (its hash suffix as Warp's names carry it), one graph launch, a read to the host."""
    out = []
    for _ in range(2):
        out.append(activity("forward kernel splat_a1b2c3d4", wp.TIMING_KERNEL, 2.0))
        for ms in (0.1, 0.2, 0.6):
            out.append(activity("forward kernel tiny_0f0f0f0f", wp.TIMING_KERNEL, ms))
        out.append(activity("graph launch", wp.TIMING_GRAPH, 1.0))
        out.append(activity("memcpy DtoH", wp.TIMING_MEMCPY, 0.01))
    return out


def recorded(graph):
    rec = LaunchRecorder()
    rec.direct["splat"] = {"launches": 2, "bytes": 2 * 4_000_000_000}  # 4 GB a launch
    rec.direct["tiny"] = {"launches": 5, "bytes": 500}  # one launch missed: no estimate
    rec.graph_contents[graph] = [("apply_stencil", 1_000_000_000), ("cg_update_p", 500_000_000)]
    rec.graphs_launched = [graph, graph]
    return rec


def test_rows_per_kernel_sorted_by_time_with_bytes_and_bandwidth():
    graph = FakeGraph()
    p = aggregate(two_steps(), 2, recorded(graph))
    names = [r["name"] for r in p["rows"]]
    assert names[0] == "splat"  # 2 ms a step, the largest
    assert names[1] == "graph 1, 2 launches: apply_stencil, cg_update_p"
    assert names[2:] == ["tiny", "memcpy DtoH"]
    splat, graph_row, tiny, read = p["rows"]
    assert splat["launches_per_step"] == 1 and splat["ms_per_step"] == pytest.approx(2.0)
    assert splat["bytes_per_step"] == pytest.approx(4e9)
    assert splat["gb_per_s"] == pytest.approx(2000.0)  # 4 GB in 2 ms
    assert graph_row["kind"] == "graph" and graph_row["gb_per_s"] == pytest.approx(1500.0)  # 1.5 GB in 1 ms
    assert tiny["launches_per_step"] == 3 and tiny["median_ms_per_launch"] == pytest.approx(0.2)
    assert tiny["ms_per_step"] == pytest.approx(0.9)
    assert tiny["bytes_per_step"] is None and tiny["gb_per_s"] is None  # 6 timed, 5 recorded
    assert read["kind"] == "memcpy"
    assert sum(r["share"] for r in p["rows"]) == pytest.approx(1.0)
    assert p["timed_ms_per_step"] == pytest.approx(3.91)


def test_counts_a_graph_as_the_launches_it_holds_and_reads_as_round_trips():
    p = aggregate(two_steps(), 2, recorded(FakeGraph()))
    assert p["launches_per_step"] == pytest.approx(4 + 2)  # 4 direct kernels + 2 inside the graph
    assert p["graph_launches_per_step"] == 1 and p["graph_contents_known"]
    assert p["host_reads_per_step"] == 1 and p["host_writes_per_step"] == 0
    assert p["graphs"] == {"graph 1, 2 launches: apply_stencil, cg_update_p": {"apply_stencil": 1, "cg_update_p": 1}}


def test_graphs_holding_the_same_kernels_keep_rows_of_their_own():
    first, second = FakeGraph(), FakeGraph()
    rec = recorded(first)
    rec.graph_contents[second] = rec.graph_contents[first]
    rec.graphs_launched = [first, second]
    rows = {r["name"]: r for r in aggregate(two_steps(), 2, rec)["rows"]}
    assert rows["graph 1, 2 launches: apply_stencil, cg_update_p"]["launches_per_step"] == 0.5
    assert rows["graph 2, 2 launches: apply_stencil, cg_update_p"]["launches_per_step"] == 0.5


def test_without_a_recorder_rows_keep_names_and_have_no_bytes():
    p = aggregate(two_steps(), 2)
    assert {r["name"] for r in p["rows"]} == {"splat", "tiny", "graph launch", "memcpy DtoH"}
    assert all(r["bytes_per_step"] is None for r in p["rows"])
    assert not p["graph_contents_known"]


def test_profile_goes_into_json_and_a_table():
    p = aggregate(two_steps(), 2, recorded(FakeGraph()))
    assert json.loads(json.dumps(p))["rows"][0]["name"] == "splat"
    table = format_profile(p, "kernel by kernel").splitlines()
    assert "6.0 launches" in table[0] and "1.0 host reads" in table[0]
    assert table[2].split()[0] == "2.0000" and table[2].endswith("splat (kernel)")
    assert "4000.00" in table[2] and "2000.0" in table[2]  # MB per step, GB/s


def test_launch_bytes_counts_each_array_once(cpu):
    a = wp.zeros(100, dtype=float, device=cpu)
    b = wp.zeros(10, dtype=wp.vec3, device=cpu)
    assert launch_bytes([a, b, 2.5, a]) == 400 + 120


@wp.struct
class Pair:
    left: wp.array(dtype=float)
    right: wp.array(dtype=wp.int8)


@wp.kernel
def add_one(x: wp.array(dtype=float), pair: Pair):
    i = wp.tid()
    x[i] = x[i] + pair.left[i] + float(pair.right[i])


def test_recorder_counts_direct_launches_and_restores_warp(cpu):
    x = wp.zeros(16, dtype=float, device=cpu)
    pair = Pair()
    pair.left = wp.ones(16, dtype=float, device=cpu)
    pair.right = wp.zeros(16, dtype=wp.int8, device=cpu)
    launch = wp.launch
    with LaunchRecorder() as rec:
        wp.launch(add_one, dim=16, inputs=[x, pair], device=cpu)  # not counting: not recorded
        rec.counting = True
        for _ in range(3):
            wp.launch(add_one, dim=16, inputs=[x, pair], device=cpu)
    assert wp.launch is launch
    assert rec.direct["add_one"] == {"launches": 3, "bytes": 3 * (64 + 64 + 16)}
    assert x.numpy()[0] == 4.0  # the wrapped launches ran


def test_recorder_keeps_what_a_graph_holds_and_counts_its_launches(cpu):
    x = wp.zeros(16, dtype=float, device=cpu)
    pair = Pair()
    pair.left = wp.ones(16, dtype=float, device=cpu)
    pair.right = wp.zeros(16, dtype=wp.int8, device=cpu)
    wp.load_module(add_one.module, device=cpu)
    with LaunchRecorder() as rec:
        with wp.ScopedCapture(device=cpu) as capture:  # a CPU graph: Warp runs nothing yet
            for _ in range(2):
                wp.launch(add_one, dim=16, inputs=[x, pair], device=cpu)
        rec.counting = True
        for _ in range(3):
            wp.capture_launch(capture.graph)
    assert rec.graph_contents[capture.graph] == [("add_one", 144), ("add_one", 144)]
    assert rec.graphs_launched == [capture.graph] * 3
    assert not rec.direct  # launched inside the graph, not directly
    assert x.numpy()[0] == 6.0
    assert wp.capture_begin is rec._saved["capture_begin"]


def test_profile_steps_pairs_warps_results_with_what_was_launched(cpu, monkeypatch):
    """Both profiles, with Warp's timing faked (there is none on the CPU): each step launches
    add_one directly and a graph of two add_one launches."""
    x = wp.zeros(16, dtype=float, device=cpu)
    pair = Pair()
    pair.left = wp.ones(16, dtype=float, device=cpu)
    pair.right = wp.zeros(16, dtype=wp.int8, device=cpu)
    wp.load_module(add_one.module, device=cpu)
    steps = []
    fake = [activity("forward kernel add_one_12345678", wp.TIMING_KERNEL, 0.001),
            activity("graph launch", wp.TIMING_GRAPH, 0.002)]  # fmt: skip
    monkeypatch.setattr(wp, "timing_begin", lambda cuda_filter: steps.clear())
    monkeypatch.setattr(wp, "timing_end", lambda: fake * len(steps))
    modes = []

    @contextlib.contextmanager
    def uncaptured():
        modes.append("uncaptured")
        yield

    with LaunchRecorder() as rec:
        with wp.ScopedCapture(device=cpu) as capture:
            for _ in range(2):
                wp.launch(add_one, dim=16, inputs=[x, pair], device=cpu)

        def step():
            steps.append(1)
            wp.launch(add_one, dim=16, inputs=[x, pair], device=cpu)
            wp.capture_launch(capture.graph)

        p = profile_steps(step, 4, rec, uncaptured, cpu)
    assert modes == ["uncaptured"]
    for profile in p["as_run"], p["kernels"]:
        assert profile["steps"] == 4 and profile["launches_per_step"] == 3  # 1 direct + 2 in the graph
        rows = {r["name"]: r for r in profile["rows"]}
        assert rows["add_one"]["bytes_per_step"] == 144 and rows["add_one"]["gb_per_s"] == pytest.approx(0.144)
        assert rows["graph 1, 2 launches: add_one"]["bytes_per_step"] == 288
    assert x.numpy()[0] == 8 * 3.0  # every step ran its three launches


def test_profile_needs_cuda(cpu):
    with pytest.raises(UserError, match="--device cuda"):
        require_cuda(cpu)
