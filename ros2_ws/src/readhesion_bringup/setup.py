from glob import glob

from setuptools import find_packages, setup

PACKAGE = "readhesion_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/scenarios", sorted(glob("scenarios/*.yaml"))),
        (f"share/{PACKAGE}/foxglove", sorted(glob("share/foxglove/*.json"))),
        (f"share/{PACKAGE}/sweeps", sorted(glob("sweeps/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="readhesion-hil maintainers",
    maintainer_email="maintainers@readhesion-hil.org",
    description=(
        "Scenarios, the graph planner and runner (in-process or one process per node), the driver stage and the readhesion command line."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "driver_node = readhesion_bringup.driver_node:main",
            "dut_node = readhesion_bringup.dut:main",
            "ring_node = readhesion_bringup.ring:main",
        ],
    },
)
