"""Per-kernel profile of solver steps on a CUDA device (``gridwaves bench --profile``).

Times every launch of a few steps with Warp's CUDA activity timing
(``wp.timing_begin`` / ``wp.timing_end``, which puts CUDA events around each kernel,
built-in kernel, copy, memset and graph launch) and aggregates the results per name:
launches per step, ms per step, median ms per launch.

Bytes are an estimate, not a measurement: while profiling, Warp's launch and capture
functions are wrapped by ``LaunchRecorder``, which adds up, for each launch,
the full size of every array among its arguments (arrays inside struct arguments too),
each array once. That counts an array a kernel reads and writes once, and one it touches
only in part (water cells, a band) in full. Achieved GB/s is that estimate over the
measured time. Launches that do not go through ``wp.launch`` (Warp's own sort, scan and
reductions) get no estimate.

A graph launch is one timed activity: Warp's timing does not split it into its kernels.
The recorder keeps what each graph was recorded with (when it was recorded while the
recorder was installed), so a graph row names the kernels it holds and the launch count
per step counts a graph as the launches inside it (a conditional loop's body once).

Activity timing exists only for CUDA: on the CPU ``require_cuda`` says so.
"""

from __future__ import annotations

import contextlib
import inspect
import re
import statistics
import weakref
from collections import Counter, defaultdict

import warp as wp

from .errors import UserError

KERNEL_PREFIX = "forward kernel "
GRAPH_ACTIVITY = "graph launch"
HOST_READ = "memcpy DtoH"
KINDS = {wp.TIMING_KERNEL: "kernel", wp.TIMING_KERNEL_BUILTIN: "builtin", wp.TIMING_MEMCPY: "memcpy",
         wp.TIMING_MEMSET: "memset", wp.TIMING_GRAPH: "graph"}  # fmt: skip


def require_cuda(device):
    """Raise a UserError unless ``device`` is a CUDA device."""
    if not device.is_cuda:
        raise UserError(
            f"--profile: per-kernel timing uses Warp's CUDA activity timing, which the {device} device does not "
            "have; run it with --device cuda, or drop --profile for the per-phase times, which work on the CPU"
        )


def recorder(profile, device):
    """What a bench installs before it builds the solver, so that it sees every graph being
    recorded: a ``LaunchRecorder`` when ``profile`` (a UserError unless ``device`` is a CUDA
    device), else a context that does nothing (and gives None)."""
    if not profile:
        return contextlib.nullcontext()
    require_cuda(device)
    return LaunchRecorder()


def array_bytes(value, seen=None):
    """Bytes of the arrays in one launch argument (a Warp array, or a struct holding arrays),
    each array counted once per launch (``seen`` holds the pointers already counted)."""
    seen = set() if seen is None else seen
    if wp.types.is_array(value):
        if value.ptr is None or value.ptr in seen:
            return 0
        seen.add(value.ptr)
        return value.size * wp.types.type_size_in_bytes(value.dtype)
    if hasattr(value, "_ctype"):  # a Warp struct instance: its fields are plain attributes
        return sum(array_bytes(v, seen) for k, v in vars(value).items() if k != "_ctype")
    return 0


def launch_bytes(args):
    """Estimated bytes one launch moves: its array arguments' sizes, each array once."""
    seen = set()
    return sum(array_bytes(a, seen) for a in args)


class LaunchRecorder:
    """Wraps Warp's launch and capture functions while installed (a context manager).

    It keeps, for each kernel launched directly while ``counting``, its launch count and
    estimated bytes (per kernel name); for each graph recorded meanwhile (between
    ``wp.capture_begin`` and ``wp.capture_end``, which ``wp.ScopedCapture`` calls), the
    kernels and bytes launched into it; and the graphs launched while ``counting``, in order.
    """

    WRAPPED = ("launch", "launch_tiled", "capture_begin", "capture_end", "capture_launch")

    def __init__(self):
        self.direct = defaultdict(lambda: {"launches": 0, "bytes": 0})  # per kernel key
        self.graph_contents = weakref.WeakKeyDictionary()  # graph -> [(kernel key, bytes), ...]
        self.graphs_launched = []
        self.counting = False  # direct launches cost a byte count only while timed
        self._recording = []  # the launches of each capture under way, innermost last
        self._saved = {}

    def __enter__(self):
        saved = self._saved = {name: getattr(wp, name) for name in self.WRAPPED}
        signature = inspect.signature(saved["launch"])  # launch_tiled takes the same arguments

        def noting(launcher):
            def launch(*args, **kwargs):
                result = launcher(*args, **kwargs)
                if self._recording or self.counting:
                    self._note(signature.bind(*args, **kwargs).arguments)
                return result

            return launch

        def capture_begin(*args, **kwargs):
            result = saved["capture_begin"](*args, **kwargs)
            self._recording.append([])
            return result

        def capture_end(*args, **kwargs):
            try:
                graph = saved["capture_end"](*args, **kwargs)
            finally:
                launches = self._recording.pop() if self._recording else []
            self.graph_contents[graph] = launches
            return graph

        def capture_launch(graph, *args, **kwargs):
            if self.counting:
                self.graphs_launched.append(graph)
            return saved["capture_launch"](graph, *args, **kwargs)

        wp.launch, wp.launch_tiled = noting(saved["launch"]), noting(saved["launch_tiled"])
        wp.capture_begin, wp.capture_end, wp.capture_launch = capture_begin, capture_end, capture_launch
        return self

    def __exit__(self, *exc):
        for name, fn in self._saved.items():
            setattr(wp, name, fn)

    def _note(self, call):
        """One launch, from ``wp.launch``'s arguments by name."""
        kernel = call["kernel"]
        nbytes = launch_bytes([*call.get("inputs", ()), *call.get("outputs", ())])
        if self._recording:
            self._recording[-1].append((kernel.key, nbytes))
        else:
            entry = self.direct[kernel.key]
            entry["launches"] += 1
            entry["bytes"] += nbytes


def kernel_key(activity):
    """The kernel's name (its ``key``) from Warp's activity name ``forward kernel <key>_<hash>``."""
    return re.sub(r"_[0-9a-f]{8}$", "", activity.removeprefix(KERNEL_PREFIX))


def _graph_label(number, contents):
    """A graph's row name: its number in order of first launch, and what it holds."""
    if not contents:
        return f"graph {number} (contents not recorded)"
    names = list(dict.fromkeys(name for name, _ in contents))
    shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
    return f"graph {number}, {len(contents)} launches: {shown}"


def aggregate(results, steps, recorder=None):
    """The per-name table of ``steps`` steps' timing results.

    Args:
        results: Warp ``TimingResult``-like objects (``name``, ``filter``, ``elapsed`` in ms), in
            launch order.
        steps: how many steps they cover.
        recorder: the ``LaunchRecorder`` that watched the same steps, for byte estimates and
            graph contents, or None.

    Returns:
        dict: ``rows`` (sorted by ms per step, largest first), each with ``name``, ``kind``,
        ``launches_per_step``, ``ms_per_step``, ``median_ms_per_launch``, ``share`` of the
        timed total, ``bytes_per_step`` and ``gb_per_s`` (None where no estimate);
        ``timed_ms_per_step`` (the rows' sum: device time, not wall time);
        ``launches_per_step`` (kernels and built-ins, a graph counted as the launches it
        holds), ``graph_launches_per_step``, ``host_reads_per_step`` (device-to-host copies:
        each one waits for the device, a round trip), ``host_writes_per_step``; ``graphs``:
        for each graph row, the kernels recorded into it and how often.
    """
    groups = defaultdict(list)
    kinds = {}
    launched = list(recorder.graphs_launched) if recorder is not None else []
    graphs = [r for r in results if r.filter == wp.TIMING_GRAPH]
    # graph activities and recorded graph launches pair up in order when their counts agree
    paired = recorder is not None and len(launched) == len(graphs)
    contents_of, numbered = {}, []
    g = 0
    for r in results:
        name = r.name
        if r.filter == wp.TIMING_KERNEL:
            name = kernel_key(name)
        elif r.filter == wp.TIMING_GRAPH and paired:
            # one row per graph: the pressure and density solves' graphs hold the same kernels
            graph = launched[g]
            number = next((i for i, seen in enumerate(numbered) if seen is graph), None)
            if number is None:
                number = len(numbered)
                numbered.append(graph)
            contents = recorder.graph_contents.get(graph)
            name = _graph_label(number + 1, contents)
            contents_of[name] = contents
            g += 1
        groups[name].append(r.elapsed)
        kinds[name] = KINDS.get(r.filter, "other")

    rows = []
    for name, times in groups.items():
        nbytes = None
        recorded = recorder.direct.get(name) if recorder is not None and kinds[name] == "kernel" else None
        # only where every timed launch was recorded (not Warp's own launches of a same-named kernel)
        if recorded is not None and recorded["launches"] == len(times):
            nbytes = recorded["bytes"]
        elif kinds[name] == "graph" and contents_of.get(name):
            nbytes = len(times) * sum(b for _, b in contents_of[name])
        total = sum(times)
        rows.append({
            "name": name,
            "kind": kinds[name],
            "launches_per_step": len(times) / steps,
            "ms_per_step": total / steps,
            "median_ms_per_launch": statistics.median(times),
            "bytes_per_step": None if nbytes is None else nbytes / steps,
            "gb_per_s": None if nbytes is None or total <= 0 else nbytes / (total * 1e-3) / 1e9,
        })  # fmt: skip
    rows.sort(key=lambda row: row["ms_per_step"], reverse=True)
    timed = sum(row["ms_per_step"] for row in rows)
    for row in rows:
        row["share"] = row["ms_per_step"] / timed if timed > 0 else 0.0

    count = Counter(r.filter for r in results)
    inside = sum(len(contents_of[row["name"]] or ()) * row["launches_per_step"] for row in rows
                 if row["kind"] == "graph" and contents_of.get(row["name"]))  # fmt: skip
    return {
        "steps": steps,
        "rows": rows,
        "timed_ms_per_step": timed,
        "launches_per_step": (count[wp.TIMING_KERNEL] + count[wp.TIMING_KERNEL_BUILTIN]) / steps + inside,
        "graph_launches_per_step": count[wp.TIMING_GRAPH] / steps,
        "graph_contents_known": paired or not graphs,
        "host_reads_per_step": sum(r.name == HOST_READ for r in results) / steps,
        "host_writes_per_step": sum(r.name == "memcpy HtoD" for r in results) / steps,
        "graphs": {name: dict(Counter(k for k, _ in contents)) for name, contents in contents_of.items() if contents},
    }


def time_steps(step, steps, recorder):
    """Run ``step()`` ``steps`` times under Warp's activity timing (all CUDA activities),
    the recorder counting; returns ``aggregate`` of the results."""
    recorder.direct.clear()
    recorder.graphs_launched = []
    recorder.counting = True
    wp.timing_begin(cuda_filter=wp.TIMING_ALL)
    try:
        for _ in range(steps):
            step()
    finally:
        results = wp.timing_end()
        recorder.counting = False
    return aggregate(results, steps, recorder)


def profile_steps(step, steps, recorder, uncaptured, device):
    """The two profiles of ``steps`` steps each: ``as_run`` (steps as the solver runs them,
    graphs included: the launch, graph and round-trip counts) and ``kernels`` (the same
    steps inside the ``uncaptured()`` context, where the backend launches its kernels one
    by one, so that each has its own row).

    The as-run steps are also the CUDA profiler's range (``wp.cuda_profiler_start``), so
    that ``nsys profile --capture-range=cudaProfilerApi --cuda-graph-trace=node`` traces
    them alone, kernels inside graphs included."""
    wp.cuda_profiler_start(device)
    try:
        as_run = time_steps(step, steps, recorder)
    finally:
        wp.cuda_profiler_stop(device)
    with uncaptured():
        kernels = time_steps(step, steps, recorder)
    return {"as_run": as_run, "kernels": kernels}


def format_profile(profile, title, limit=40):
    """The profile as a text table, largest ms per step first (``limit`` rows at most)."""
    lines = [
        f"  {title}: {profile['timed_ms_per_step']:.3f} ms of device activity per step over {profile['steps']} "
        f"steps; {profile['launches_per_step']:.1f} launches, {profile['graph_launches_per_step']:.1f} graph "
        f"launches, {profile['host_reads_per_step']:.1f} host reads (round trips) per step",
        f"    {'ms/step':>9s} {'share':>6s} {'launches':>9s} {'ms/launch':>10s} {'MB/step':>9s} {'GB/s':>7s}  name",
    ]
    for row in profile["rows"][:limit]:
        mb = "-" if row["bytes_per_step"] is None else f"{row['bytes_per_step'] / 1e6:9.2f}"
        gbs = "-" if row["gb_per_s"] is None else f"{row['gb_per_s']:7.1f}"
        numbers = f"{row['ms_per_step']:9.4f} {100 * row['share']:5.1f}% {row['launches_per_step']:9.2f}"
        name = f"{row['name']} ({row['kind']})"
        lines.append(f"    {numbers} {row['median_ms_per_launch']:10.5f} {mb:>9s} {gbs:>7s}  {name}")
    if len(profile["rows"]) > limit:
        lines.append(f"    ... {len(profile['rows']) - limit} more rows in the JSON")
    return "\n".join(lines)


def format_report(profile):
    """Both profiles of ``profile_steps`` as text: the as-run summary, then the kernel table."""
    return "\n".join([format_profile(profile["as_run"], "as run (a graph is one row)", limit=12),
                      format_profile(profile["kernels"], "kernel by kernel", limit=40)])  # fmt: skip
