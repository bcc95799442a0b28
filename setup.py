"""fountain_sim: an ament_python package (also a plain pip-installable Python package)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "fountain_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["scenes/*.yaml", "data/*.csv", "config/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/scenes", glob(f"{PACKAGE}/scenes/*.yaml")),
        (f"share/{PACKAGE}/config", glob(f"{PACKAGE}/config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="fountain_sim maintainers",
    maintainer_email="maintainers@fountain-sim.org",
    description="3D SPH water fountain as a ROS 2 node, bridged to Rerun",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "fountain_sim = fountain_sim.ros.sim_node:main",
            "fountain_bridge = fountain_sim.ros.bridge_node:main",
            "fountain_param = fountain_sim.ros.param_cli:main",
            "fountain_bench = fountain_sim.bench:main",
        ],
    },
)
