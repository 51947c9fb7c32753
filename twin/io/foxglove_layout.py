"""A Foxglove layout for the twin's channels (:mod:`twin.io.foxglove`), built with foxglove-sdk's
layout classes (``foxglove.layouts``): the 3D panel (frames, meshes, trails; following the first
robot's ``base_link``, fixed in ``world``, a 0.5 m ground grid), plots of the tracking error e
and the torques u, the casters' angles, and the raw state message.

``docs/foxglove-layout.json`` is :func:`layout` of ``robot0``; import it in Foxglove
(Layouts, Import from file) and open a recording or ``ws://127.0.0.1:PORT``.
"""

from __future__ import annotations

import json

import foxglove.layouts as fl

from twin import protocol
from twin.io.foxglove import TRAILS_TOPIC, WORLD, frame, tracking_topic

__all__ = ["layout"]


def _plot(title: str, topic: str, field: str, keys: tuple[str, ...], unit: str) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"{topic}.{field}.{k}", label=f"{field} {k}") for k in keys],
        y_axis_label=unit, show_legend=True))


def layout(robot: str = "robot0") -> str:
    """The layout's JSON for ``robot`` (its plots; the 3D panel shows every robot), indented."""
    topic = tracking_topic(robot)
    three_d = fl.ThreeDeePanel(title="omnitwin", config=fl.ThreeDeeConfig(
        follow_tf=frame(robot, "base_link"), fixed_frame=WORLD, follow_mode="follow-position",
        layers={"grid": fl.BaseRendererGridLayerSettings(frame_id=WORLD, size=20.0, divisions=40.0)},
        topics={"/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                TRAILS_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))
    plots = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=_plot("tracking error e (Eq 33)", topic, "e", ("x", "y", "phi"), "m, rad")),
        fl.SplitItem(content=_plot("wheel torques u", topic, "u", ("r1", "l1", "r2", "l2"), "N m")),
        fl.SplitItem(content=_plot("caster angles", topic, "steer", ("phi1", "phi2"), "rad")),
        fl.SplitItem(content=fl.RawMessagesPanel(title="state", config=fl.RawMessagesConfig(
            topic_path=protocol.state_key(robot)))),
    ])
    content = fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=3, content=three_d),
                                                       fl.SplitItem(proportion=2, content=plots)])
    return json.dumps(json.loads(fl.Layout(content=content).to_json()), indent=2) + "\n"
