from setuptools import find_packages, setup

PACKAGE = "readhesion_recording"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="readhesion-hil maintainers",
    maintainer_email="maintainers@readhesion-hil.org",
    description="MCAP recording of the graph: the rosbag2/MCAP writer, the recorder node, recovery of truncated bags, replay.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder_node = readhesion_recording.recorder:main",
        ],
    },
)
