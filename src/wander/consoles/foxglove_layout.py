"""The Foxglove layout for a WANDER robot (``wander foxglove-layout``), built
with the SDK's layout types; deploy/foxglove/wander-layout.json is this for
robot ``wander1`` (a test keeps them equal). It opens with:

- a plot of the planar force |F| = hypot(Fx, Fy) [N] on the sensor and the
  base's planar speed hypot(vx, vy) [m/s] (a layout script computes both);
- the safety state over time, and its current value;
- the 3D panel with the robot (odom -> base_link), its pose and the path it walked;
- the admittance parameters (Parameters panel: the bridge's capability).

Topics are the recordings' (``wander/<robot_id>/...``): the layout works on a
live bridge and on an MCAP file opened in Foxglove alike. A topic that does
not start with "/" is quoted in a message path.
"""

from __future__ import annotations

import foxglove.layouts as fl

from wander.bus.contract import Keys

SCRIPT_OUTPUT = "/foxglove_script/wander/effort_speed"

_SCRIPT = """// |F| and speed for the plot: the planar force on the sensor [N] and the base's planar speed [m/s].
// Written for WANDER (wander foxglove-layout); inputs are the recordings' topics.
export const inputs = ["{wrench}", "{odom}"];
export const output = "{output}";

type Output = {{ planar_force_n?: number; speed_m_s?: number }};

export default function script(event: {{ topic: string; message: any }}): Output | undefined {{
  const m = event.message;
  if (event.topic === "{wrench}") {{
    return {{ planar_force_n: Math.hypot(m.force.x, m.force.y) }};
  }}
  if (event.topic === "{odom}") {{
    return {{ speed_m_s: Math.hypot(m.vx, m.vy) }};
  }}
  return undefined;
}}
"""


def _path(topic: str, field: str) -> str:
    return f'"{topic}".{field}' if not topic.startswith("/") else f"{topic}.{field}"


def layout(robot_id: str = "wander1") -> fl.Layout:
    k = Keys(robot_id)
    plot = fl.PlotPanel(title="|F| [N] and speed [m/s]", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{SCRIPT_OUTPUT}.planar_force_n", label="|F| planar force [N]"),
        fl.PlotSeries(value=f"{SCRIPT_OUTPUT}.speed_m_s", label="speed [m/s]", use_right_y_axis=True),
    ]))
    safety = fl.StateTransitionsPanel(title="safety state", config=fl.StateTransitionsConfig(paths=[
        fl.StateTransitionsSeries(value=_path(k.safety, "state"), label="safety"),
        fl.StateTransitionsSeries(value=_path(k.safety, "estop_latched"), label="e-stop latched"),
    ]))
    indicator = fl.IndicatorPanel(title="safety now", config=fl.IndicatorConfig(
        path=_path(k.safety, "state"), style="background", fallback_color="#a0a0a0", fallback_label="no data",
        rules=[fl.IndicatorRule(raw_value="ok", operator="=", color="#2e7d32", label="ok"),
               fl.IndicatorRule(raw_value="waiting", operator="=", color="#f9a825", label="waiting"),
               fl.IndicatorRule(raw_value="fault", operator="=", color="#c62828", label="fault"),
               fl.IndicatorRule(raw_value="estop", operator="=", color="#6a1b9a", label="E-STOP")]))
    three_d = fl.ThreeDeePanel(title="robot path (odom frame)", config=fl.ThreeDeeConfig(
        follow_tf="odom",
        topics={
            f"{k.prefix}/base/odom/pose": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow"),
            f"{k.prefix}/base/odom/path": fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.03),
        }))
    params = fl.ParametersPanel(title="admittance parameters")
    left = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=3, content=plot),
        fl.SplitItem(proportion=1, content=indicator),
        fl.SplitItem(proportion=2, content=safety),
    ])
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=3, content=three_d),
        fl.SplitItem(proportion=2, content=params),
    ])
    script = _SCRIPT.format(wrench=k.wrench, odom=k.odom, output=SCRIPT_OUTPUT)
    return fl.Layout(
        content=fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=1, content=left),
                                                          fl.SplitItem(proportion=1, content=right)]),
        user_scripts={"wander-effort-speed": fl.UserScript(name="WANDER |F| and speed", source_code=script)})


def layout_json(robot_id: str = "wander1") -> str:
    import json

    return json.dumps(json.loads(layout(robot_id).to_json()), indent=2) + "\n"
