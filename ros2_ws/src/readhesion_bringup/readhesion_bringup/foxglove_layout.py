"""The Foxglove layout of a run: the panels of the run overview plot (plots.plot_run) for a bag
or the live view. Built with foxglove-sdk's layout types (foxglove.layouts), written to
share/readhesion_bringup/foxglove/run_overview.json (installed by setup.py; a test keeps the
file equal to ``overview_layout()``):

    python -m readhesion_bringup.foxglove_layout > .../share/foxglove/run_overview.json

Speeds in km/h need a product (omega x rolling radius), which a Plot's message path cannot
form: a user script stored in the layout publishes them on ``SPEEDS_TOPIC`` inside the app.
"""

from __future__ import annotations

import json
from typing import Any

from readhesion_common.topics import (
    DIAGNOSTICS,
    TORQUE_COMMAND,
    VIBRATION_STATUS,
    WHEELSET_STATE,
)

SPEEDS_TOPIC = "/foxglove_script/speeds_kmh"
SPEEDS_SCRIPT = f"""// Wheel surface and vehicle speeds in km/h (the run overview's first plot).
import {{ Input }} from "./types.ts";

type Output = {{ vehicle: number; left_wheel: number; right_wheel: number }};

export const inputs = ["{WHEELSET_STATE.name}"];
export const output = "{SPEEDS_TOPIC}";

export default function script(event: Input<"{WHEELSET_STATE.name}">): Output {{
  const m = event.message;
  return {{
    vehicle: m.vehicle_speed * 3.6,
    left_wheel: m.omega_left * m.rolling_radius_left * 3.6,
    right_wheel: m.omega_right * m.rolling_radius_right * 3.6,
  }};
}}
"""

PLOTS: tuple[tuple[str, tuple[tuple[str, str], ...]], ...] = (
    (
        "Wheel surface and vehicle speeds [km/h]",
        (
            (f"{SPEEDS_TOPIC}.vehicle", "vehicle"),
            (f"{SPEEDS_TOPIC}.left_wheel", "left wheel"),
            (f"{SPEEDS_TOPIC}.right_wheel", "right wheel"),
        ),
    ),
    (
        "Creepage of both wheels against lambda* (creepage at the curve's peak) [1]",
        (
            (f"{WHEELSET_STATE.name}.creepage_left", "creepage left"),
            (f"{WHEELSET_STATE.name}.creepage_right", "creepage right"),
            (f"{WHEELSET_STATE.name}.creepage_at_peak_left", "lambda* left"),
            (f"{WHEELSET_STATE.name}.creepage_at_peak_right", "lambda* right"),
        ),
    ),
    (
        "Axle shaft torque [N m]",
        ((f"{WHEELSET_STATE.name}.shaft_torque", "shaft torque (true)"),),
    ),
    (
        "Vibration detector: magnitude against threshold [N m]",
        (
            (f"{VIBRATION_STATUS.name}.magnitude", "vibration magnitude at f_n"),
            (f"{VIBRATION_STATUS.name}.threshold", "threshold"),
        ),
    ),
    (
        "Driver demand and re-adhesion controller command [N m]",
        (
            (f"{TORQUE_COMMAND.name}.driver_demand", "driver demand"),
            (f"{TORQUE_COMMAND.name}.command", "command to drive"),
        ),
    ),
)
STATES: tuple[tuple[str, str], ...] = (
    (f"{TORQUE_COMMAND.name}.mode", "controller mode"),
    (f"{VIBRATION_STATUS.name}.slip", "slip detected"),
)


def layout_topics() -> list[str]:
    """The graph's topics the layout's panels subscribe to (its script's input included)."""
    paths = [p for _, series in PLOTS for p, _ in series] + [p for p, _ in STATES]
    topics = {p.rpartition(".")[0] for p in paths} - {SPEEDS_TOPIC}
    return sorted(topics | {WHEELSET_STATE.name, DIAGNOSTICS.name})


def overview_layout() -> Any:
    """The run overview as a foxglove.layouts.Layout: five plots and the controller's mode
    in a column, /diagnostics beside them."""
    import foxglove.layouts as fl

    def plot(title: str, series: tuple[tuple[str, str], ...]) -> Any:
        config = fl.PlotConfig(
            paths=[fl.PlotSeries(value=path, label=label) for path, label in series],
            show_legend=True,
            is_synced=True,
        )
        return fl.SplitItem(content=fl.PlotPanel(title=title, config=config))

    states = fl.StateTransitionsPanel(
        title="Controller mode and slip flag",
        config=fl.StateTransitionsConfig(
            paths=[fl.StateTransitionsSeries(value=p, label=label) for p, label in STATES],
            is_synced=True,
        ),
    )
    column = fl.SplitContainer(
        direction="column",
        items=[*(plot(t, s) for t, s in PLOTS), fl.SplitItem(proportion=0.7, content=states)],
    )
    side = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(
                content=fl.DiagnosticsSummaryPanel(
                    title="Node health (/diagnostics)",
                    config=fl.DiagnosticsSummaryConfig(
                        topic_to_render=DIAGNOSTICS.name, seconds_until_stale=5.0
                    ),
                )
            ),
            fl.SplitItem(
                content=fl.DiagnosticsDetailPanel(
                    config=fl.DiagnosticsDetailConfig(
                        topic_to_render=DIAGNOSTICS.name, selected_name="controller"
                    ),
                )
            ),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[fl.SplitItem(proportion=3, content=column), fl.SplitItem(content=side)],
        ),
        user_scripts={"speeds": fl.UserScript(name="speeds in km/h", source_code=SPEEDS_SCRIPT)},
    )


def overview_json() -> str:
    """The layout as the installed file holds it (indented, newline at the end)."""
    return json.dumps(json.loads(overview_layout().to_json()), indent=2) + "\n"


if __name__ == "__main__":
    print(overview_json(), end="")
