"""Print the pure-core Python modules (those importing neither rclpy nor ROS messages) for mypy."""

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


def pure_core_modules() -> list[Path]:
    """Modules of the project's packages that import no ROS at all."""
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / "ros2_ws" / "src" / package / package).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            if not any(marker in text for marker in ROS_IMPORT):
                found.append(path.relative_to(ROOT))
    return found


if __name__ == "__main__":
    print(" ".join(str(p) for p in pure_core_modules()))
