"""The viewer layouts shipped with motioncard: the paper's signals at once, for a log or a live run.

One description (``PLOTS``, the polar scene, the event log) is written in two formats:
* ``foxglove``: Foxglove's layout format (version 1), built with foxglove-sdk's ``foxglove.layouts``;
  the Foxglove app imports it (Layouts, Import from file);
* ``lichtblick``: the format of Foxglove Studio 1.x that Lichtblick kept (``configById`` and a
  mosaic ``layout``); Lichtblick imports it (Layouts, Import layout).

The files for the default machine's axes are in motioncard/data/layouts/ (``motioncard layout``
prints them); tests/motioncard/viewer/test_layouts.py keeps them equal to this module, and every message path in
them a field of the log's schemas (driver/recording/schema.py).
"""

from __future__ import annotations

import json
from pathlib import Path

from driver.recording import schema as logschema
from driver.recording.live import POLAR_FRAME, POLAR_TOPIC

FORMATS = ("foxglove", "lichtblick")
DATA_DIR = Path(__file__).parents[1] / "data" / "layouts"
DEFAULT_AXES = ("x", "y")
# the default circle's centre in trajectory coordinates (30 mm, the table1 start point): the 2D
# camera looks there first; any other path is one pan away
POLAR_TARGET_MM = (-18.07, 23.94, 0.0)
POLAR_DISTANCE = 140.0


def plots(axis_names) -> list[tuple[str, list[tuple[str, str]]]]:
    """(title, [(message path, label)]) of every plot, in the order they are stacked."""
    axes = list(axis_names)
    a = logschema.axis_topic
    return [
        ("contour and tracking error (mm)", [(f"{logschema.PATH_TOPIC}.contour_error_mm", "contour error"),
                                             (f"{logschema.PATH_TOPIC}.tracking_error_mm", "tracking error")]),
        ("position and reference (mm)", [p for n in axes for p in ((f"{a(n)}.reference_mm", f"{n} reference"),
                                                                   (f"{a(n)}.position_mm", f"{n} position"))]),
        ("D/A command (V)", [(f"{a(n)}.dac_v", f"{n} D/A") for n in axes]),
        ("disturbance estimate (mm/s)", [(f"{a(n)}.disturbance_estimate_mm_s", f"{n} DOB estimate") for n in axes]),
        ("tick lateness (us)", [(f"{logschema.TIMING_TOPIC}.lateness_us", "SYNC lateness")]),
    ]


POLAR_TITLE = "polar contour error (live: /polar)"
EVENTS_TITLE = "events"


def foxglove_layout(axis_names=DEFAULT_AXES) -> dict:
    """The layout in Foxglove's format (version 1)."""
    import foxglove.layouts as fl
    stack = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=1, content=fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=path, label=label) for path, label in series])))
        for title, series in plots(axis_names)])
    polar = fl.ThreeDeePanel(title=POLAR_TITLE, config=fl.ThreeDeeConfig(
        follow_tf=POLAR_FRAME, follow_mode="follow-none",
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=POLAR_DISTANCE, phi=0.0,
                                            target=POLAR_TARGET_MM),
        topics={POLAR_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))
    events = fl.LogPanel(title=EVENTS_TITLE, config=fl.LogConfig(topic_to_render=logschema.EVENTS_TOPIC, min_log_level=1))
    side = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=3, content=polar),
                                                        fl.SplitItem(proportion=2, content=events)])
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=3, content=stack),
                                                                        fl.SplitItem(proportion=2, content=side)]))
    return json.loads(layout.to_json())


def lichtblick_layout(axis_names=DEFAULT_AXES) -> dict:
    """The layout in the Foxglove Studio 1.x format that Lichtblick imports."""
    config: dict[str, dict] = {}
    plot_ids = []
    for i, (title, series) in enumerate(plots(axis_names)):
        pid = f"Plot!mc{i}"
        plot_ids.append(pid)
        config[pid] = {"paths": [{"value": path, "label": label, "enabled": True, "timestampMethod": "receiveTime"}
                                 for path, label in series],
                       "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
                       "legendDisplay": "floating", "isSynced": True, "xAxisVal": "timestamp",
                       "foxglovePanelTitle": title}
    config["3D!mcpolar"] = {"followTf": POLAR_FRAME, "followMode": "follow-none",
                            "cameraState": {"perspective": False, "distance": POLAR_DISTANCE, "phi": 0.0,
                                            "thetaOffset": 0.0, "target": list(POLAR_TARGET_MM),
                                            "targetOffset": [0.0, 0.0, 0.0], "targetOrientation": [0.0, 0.0, 0.0, 1.0],
                                            "fovy": 45, "near": 0.5, "far": 5000},
                            "topics": {POLAR_TOPIC: {"visible": True}}, "layers": {}, "scene": {}, "transforms": {},
                            "publish": {}, "imageMode": {}, "foxglovePanelTitle": POLAR_TITLE}
    config["RosOut!mcevents"] = {"topicToRender": logschema.EVENTS_TOPIC, "minLogLevel": 1, "searchTerms": [],
                                 "foxglovePanelTitle": EVENTS_TITLE}

    def column(ids: list[str]):                 # a mosaic column of equal panels
        if len(ids) == 1:
            return ids[0]
        return {"direction": "column", "first": ids[0], "second": column(ids[1:]),
                "splitPercentage": 100.0 / len(ids)}
    mosaic = {"direction": "row", "first": column(plot_ids),
              "second": {"direction": "column", "first": "3D!mcpolar", "second": "RosOut!mcevents", "splitPercentage": 60},
              "splitPercentage": 60}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
            "layout": mosaic}


BUILDERS = {"foxglove": foxglove_layout, "lichtblick": lichtblick_layout}


def layout_text(fmt: str, axis_names=DEFAULT_AXES) -> str:
    """The layout as the file holds it (indented JSON and a final newline)."""
    if fmt not in BUILDERS:
        raise ValueError(f"layout format {fmt!r}: one of {', '.join(FORMATS)}")
    return json.dumps(BUILDERS[fmt](axis_names), indent=2) + "\n"


def shipped_path(fmt: str) -> Path:
    """The packaged viewer layout of format ``fmt`` (foxglove or lichtblick)."""
    return DATA_DIR / f"motioncard-{fmt}.json"


def message_paths(fmt: str, layout: dict) -> list[str]:
    """Every plot's message path in a layout of format ``fmt`` (for the checks)."""
    if fmt == "lichtblick":
        return [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    out: list[str] = []

    def walk(node):
        if isinstance(node, dict):
            if node.get("panelType") == "Plot":
                out.extend(p["value"] for p in node["config"]["paths"])
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
    walk(layout["content"])
    return out
