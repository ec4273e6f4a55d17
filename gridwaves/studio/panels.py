"""The studio's wave panels: one folder per wave with a control for every parameter of
``[[wave]]`` and ``[wave.curves]``, built from the case schema (``gridwaves.case.WaveSpec``).

Each control shows the parameter's unit and bounds in its label and its meaning and
allowed range in its hint, all read from the schema. Any change sends the panel's whole wave, as the
controls now read, to ``Session.replace_wave``; the schema checks it there, and its
message appears under the control it names (nothing changes until the wave is valid).
Polylines (time curves, the crest profile) are edited by their points and drawn as a plot.
"""

from __future__ import annotations

import re
import typing

import numpy as np
from viser import uplot

from ..case import CURVE_PARAMETERS, Curves, WaveSpec
from ..errors import UserError

ERROR_HTML = '<div style="color:#b00020;font-size:0.8em;padding:0 0.5em">{}</div>'
ERROR_KEY = re.compile(r"^wave\[(\d+)\]\.([a-z_]+)(?:\.([a-z_]+))?")
NUMBER_DIGITS = 6  # decimals a number control keeps
UNIT = re.compile(r"\(([a-z0-9 \-]{1,10})\)")


def _constraints(annotation):
    """The gt/ge/lt/le bounds of a (possibly Optional, Annotated) schema type, as a dict."""
    found = {}
    for meta in getattr(annotation, "__metadata__", ()):
        for name in ("gt", "ge", "lt", "le"):
            if getattr(meta, name, None) is not None:
                found[name] = getattr(meta, name)
        for inner in getattr(meta, "metadata", ()):
            for name in ("gt", "ge", "lt", "le"):
                if getattr(inner, name, None) is not None:
                    found[name] = getattr(inner, name)
    for arg in typing.get_args(annotation):
        found.update(_constraints(arg))
    return found


def describe_field(model, name):
    """(unit, allowed range, meaning) of a schema field, from its type and description."""
    field = model.model_fields[name]
    meaning = field.description or ""
    units = UNIT.findall(meaning.split(";")[0])
    bounds = _constraints(field.annotation)
    for meta in field.metadata:
        for key in ("gt", "ge", "lt", "le"):
            if getattr(meta, key, None) is not None:
                bounds[key] = getattr(meta, key)
    signs = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
    allowed = ", ".join(f"{signs[k]} {v:g}" for k, v in bounds.items()) or "any value"
    optional = type(None) in typing.get_args(field.annotation)
    if optional:
        allowed += "; empty: the default"
    return (units[-1] if units else ""), allowed, meaning


def _number_or_text(text):
    """A number typed into a text control, as a number (the schema takes no numeric text);
    anything else as typed, for the schema to name."""
    try:
        return float(text)
    except ValueError:
        return text


def _label(name, unit, allowed):
    """A control's label: the key, its unit and its bound, e.g. "height (m, > 0)"."""
    bound = allowed.split(";")[0]
    parts = [p for p in (unit, "" if bound == "any value" else bound) if p]
    return f"{name} ({', '.join(parts)})" if parts else name


class CurveEditor:
    """A polyline edited by its points: one (x, y) input per point, add and remove, and a plot.

    Args:
        gui: the server's ``GuiApi``.
        title: the polyline's key, e.g. "curves.height".
        meaning: what it is, from the schema.
        axes: labels of the two coordinates.
        points: the polyline, or None.
        on_change: called with no argument after any edit.
    """

    def __init__(self, gui, title, meaning, axes, points, on_change):
        self.gui = gui
        self.axes = axes
        self.on_change = on_change
        self.folder = gui.add_folder(title, expand_by_default=False)
        self.rows = []
        with self.folder:
            gui.add_markdown(f"{meaning}; points ({axes[0]}, {axes[1]})")
            series = (uplot.Series(label=axes[0]), uplot.Series(label=axes[1], stroke="#1f77b4", width=2))
            self.plot = gui.add_uplot(self._plot_data(points), series, scales={"x": {"time": False}}, height=140)
            self.box = gui.add_folder("points", expand_by_default=True)
            add = gui.add_button("add point")
            drop = gui.add_button("remove last point")
            self.error = gui.add_html("", visible=False)
        add.on_click(lambda _: self._add())
        drop.on_click(lambda _: self._drop())
        for p in points or ():
            self._row(tuple(float(c) for c in p))

    def _row(self, point):
        with self.box:
            row = self.gui.add_vector2(f"point {len(self.rows)}", point, step=0.01,
                                       hint=f"({self.axes[0]}, {self.axes[1]})")  # fmt: skip
            row.precision = NUMBER_DIGITS
        row.on_update(lambda _: self._changed())
        self.rows.append(row)

    def _add(self):
        last = self.rows[-1].value if self.rows else (0.0, 1.0)
        self._row((float(last[0]) + (0.5 if self.rows else 0.0), float(last[1])))
        self._changed()

    def _drop(self):
        if self.rows:
            self.rows.pop().remove()
            self._changed()

    def _changed(self):
        self._plot()
        self.on_change()

    def _plot(self):
        self.plot.data = self._plot_data(self.points())

    @staticmethod
    def _plot_data(points):
        pts = points or ((0.0, 1.0),)
        x = np.array([p[0] for p in pts], dtype=float)
        y = np.array([p[1] for p in pts], dtype=float)
        if len(x) == 1:  # a constant: drawn over a unit span
            x, y = np.array([x[0], x[0] + 1.0]), np.array([y[0], y[0]])
        return x, y

    def points(self):
        """The polyline as the inputs read, or None when it has no points."""
        return [[float(r.value[0]), float(r.value[1])] for r in self.rows] or None

    def remove(self):
        self.folder.remove()


class WavePanel:
    """The controls of one wave.

    Args:
        gui: the server's ``GuiApi``.
        session: the ``Session``.
        index: the wave's index.
        table: its resolved table.
        on_applied: called with the index after an edit was accepted.
        expand: open the folder.
    """

    def __init__(self, gui, session, index, table, on_applied, expand=False):
        self.gui, self.session, self.index, self.on_applied = gui, session, index, on_applied
        self.inputs, self.errors, self.curves = {}, {}, {}
        self.folder = gui.add_folder(f"wave {index}: {table.get('name') or ''}", expand_by_default=expand)
        with self.folder:
            for name in WaveSpec.model_fields:
                if name == "curves":
                    continue
                self._control(name, table.get(name))
            for name in CURVE_PARAMETERS:
                meaning = describe_field(Curves, name)[2]
                self.curves[name] = CurveEditor(gui, f"curves.{name}", meaning, ("t since start (s)", "factor"),
                                                table.get("curves", {}).get(name), self._changed)  # fmt: skip
            remove = gui.add_button(f"remove wave {index}", color="red")
            self.message = gui.add_html("", visible=False)
        remove.on_click(lambda _: self._remove())

    def _control(self, name, value):
        gui = self.gui
        unit, allowed, meaning = describe_field(WaveSpec, name)
        hint = f"{meaning}. Allowed: {allowed}"
        field = WaveSpec.model_fields[name]
        if name == "crest_profile":
            self.curves[name] = CurveEditor(gui, name, meaning, ("offset (m)", "factor on H"), value, self._changed)
            return
        if name == "origin":
            handle = gui.add_vector2(_label(name, unit, allowed), tuple(value), step=0.01, hint=hint)
            handle.precision = NUMBER_DIGITS
        elif field.annotation is str:
            handle = gui.add_text(name, value or "", hint=hint)
        elif field.is_required() or field.default is not None:
            handle = gui.add_number(_label(name, unit, allowed), float(value), step=0.01, hint=hint)
            handle.precision = NUMBER_DIGITS  # the arrows step by 0.01; typed values keep their digits
        else:  # an optional number: empty means the schema's default
            handle = gui.add_text(_label(name, unit, allowed), "" if value is None else str(value), hint=hint)
        self.inputs[name] = handle
        self.errors[name] = gui.add_html("", visible=False)
        handle.on_update(lambda _, key=name: self._changed(key))

    def table(self):
        """The wave as the controls read: text is passed on as typed, for the schema to judge."""
        out = {}
        for name, handle in self.inputs.items():
            value = handle.value
            if isinstance(value, str):
                value = value.strip()
                if value == "" and name != "name":
                    continue
                if name != "name":
                    value = _number_or_text(value)
            elif isinstance(value, tuple):
                value = [float(v) for v in value]
            out[name] = value
        if self.curves["crest_profile"].points() is not None:
            out["crest_profile"] = self.curves["crest_profile"].points()
        curves = {k: self.curves[k].points() for k in CURVE_PARAMETERS if self.curves[k].points() is not None}
        if curves:
            out["curves"] = curves
        return out

    def _changed(self, key=None):
        try:
            self.session.replace_wave(self.index, self.table())
        except UserError as exc:
            self.show_error(str(exc), key)
            return
        self.show_error(None)
        self.on_applied(self.index)

    def show_error(self, message, key=None):
        """Show ``message`` beside the control it names (else beside ``key``'s); None clears every message."""
        for handle in [*self.errors.values(), *(c.error for c in self.curves.values()), self.message]:
            handle.visible = False
        if message is None:
            return
        match = ERROR_KEY.match(message)
        named = match.group(3) if match and match.group(2) == "curves" else match.group(2) if match else key
        target = self.errors.get(named) or getattr(self.curves.get(named), "error", None) or self.message
        target.content = ERROR_HTML.format(message.replace("<", "&lt;"))
        target.visible = True

    def _remove(self):
        try:
            self.session.remove_wave(self.index)
        except UserError as exc:
            self.show_error(str(exc))
            return
        self.on_applied(None)

    def remove(self):
        self.folder.remove()
