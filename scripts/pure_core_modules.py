"""Print the project's Python modules for mypy: every module of the ROS packages (shell and
nodes included), or with ``--pure`` only the pure cores (those importing neither rclpy nor ROS
messages)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = (
    "traction_plant",
    "encoder_emulator",
    "readhesion_controller",
    "readhesion_bringup",
    "readhesion_analysis",
    "readhesion_recording",
    "readhesion_common",
)
ROS_IMPORT = ("import rclpy", "from rclpy", "_msgs.msg", "import readhesion_msgs", "rosidl")


def package_modules() -> list[Path]:
    """Every module of the project's packages (tests and setup.py left out)."""
    found = []
    for package in PACKAGES:
        found += sorted((ROOT / "ros2_ws" / "src" / package / package).rglob("*.py"))
    return [p.relative_to(ROOT) for p in found]


def pure_core_modules() -> list[Path]:
    """Modules of the project's packages that import no ROS at all."""
    return [
        p
        for p in package_modules()
        if not any(m in (ROOT / p).read_text(encoding="utf-8") for m in ROS_IMPORT)
    ]


if __name__ == "__main__":
    modules = pure_core_modules() if "--pure" in sys.argv[1:] else package_modules()
    print(" ".join(str(p) for p in modules))
