"""Build script of the ament_python package ``wifi_nmpc_bringup``."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = "wifi_nmpc_bringup"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
        (f"share/{PACKAGE_NAME}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE_NAME}/scenarios", glob("scenarios/*.yaml")),
        (f"share/{PACKAGE_NAME}/scenarios/stress", glob("scenarios/stress/*.yaml")),
        (f"share/{PACKAGE_NAME}/sweeps", glob("sweeps/*.yaml")),
        (f"share/{PACKAGE_NAME}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="wifi-nmpc developers",
    maintainer_email="dev@wifi-nmpc.invalid",
    description="Scenarios, experiments, orchestration, recording, replay and analysis.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "experiment = wifi_nmpc_bringup.experiments.run:main",
            "wireless_report = wifi_nmpc_bringup.experiments.wireless:main",
            "orchestrate = wifi_nmpc_bringup.graph.orchestrate:main",
            "recorder_node = wifi_nmpc_bringup.graph.recorder_node:main",
            "graph_nodes = wifi_nmpc_bringup.graph.ros_one_process:main",
            "replay = wifi_nmpc_bringup.graph.ros_replay:main",
            "analyse = wifi_nmpc_bringup.bags.analysis:main",
            "recover_bag = wifi_nmpc_bringup.bags.recovery:main",
            "design = wifi_nmpc_bringup.design:main",
            "sweep = wifi_nmpc_bringup.experiments.sweep:main",
        ],
    },
)
