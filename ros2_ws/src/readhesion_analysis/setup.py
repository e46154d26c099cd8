from setuptools import find_packages, setup

PACKAGE = "readhesion_analysis"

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
    description="Offline analysis of recorded runs: bag reading, KPIs, invariants, robustness, plots, reports and campaign tables.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [],
    },
)
