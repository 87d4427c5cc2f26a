"""``sensor-curve``: plot the IR response curve."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from sim_client.cli.argtypes import picture_path
from sim_client.plots import save_sensor_curve
from sim_client.sensors import DEFAULT_SENSORS


def register(sub: Any) -> None:
    """Add the ``sensor-curve`` command."""
    p = sub.add_parser("sensor-curve", help="plot the IR sensor response curve")
    p.add_argument(
        "--output",
        type=picture_path,
        default=Path("sensor-curve.png"),
        help="picture path, PNG unless its extension names another format matplotlib writes "
        "(default sensor-curve.png)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the plot and print the curve's table."""
    curve = DEFAULT_SENSORS.curve
    print("distance (mm)  reading")
    for mm in (0, 5, 10, 15, 20, 25, 30, 40, 50, 60):
        print(f"{mm:>13}  {curve.reading(mm / 1000.0):7.0f}")
    print(f"wrote {save_sensor_curve(args.output)}")
    return 0
