"""`readhesion info`: what this installation has (rclpy, middleware, executor, packages)."""

from __future__ import annotations

import argparse
import os

PACKAGES = (
    "readhesion_msgs",
    "readhesion_common",
    "traction_plant",
    "encoder_emulator",
    "readhesion_controller",
    "readhesion_recording",
    "readhesion_analysis",
    "readhesion_bringup",
)


def configure(parser: argparse.ArgumentParser) -> None:
    """No options."""


def run(args: argparse.Namespace) -> int:
    """Print versions and where each package's executables are, as `ros2 run` finds them."""
    from importlib.metadata import version

    import rclpy
    from ament_index_python.packages import get_package_prefix

    from readhesion_common.executors import executor_kind, make_executor

    rclpy.init()
    try:
        print(f"rclpy {version('ros-rclpy')}, RMW {os.environ.get('RMW_IMPLEMENTATION', '?')}")
        print(f"executor: {executor_kind(make_executor())}")
    finally:
        rclpy.shutdown()
    for package in PACKAGES:
        prefix = get_package_prefix(package)
        lib = os.path.join(prefix, "lib", package)
        exes = sorted(os.listdir(lib)) if os.path.isdir(lib) else []
        print(f"{package:>22}: {prefix}  {' '.join(exes)}")
    return 0
