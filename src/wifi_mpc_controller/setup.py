"""Build script of the ament_python package ``wifi_mpc_controller``."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = "wifi_mpc_controller"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
        (f"share/{PACKAGE_NAME}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="wifi-nmpc developers",
    maintainer_email="dev@wifi-nmpc.invalid",
    description="NMPC, delay-compensated NMPC and Tube-MPC with a controller node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller_node = wifi_mpc_controller.controller_node:main",
        ],
    },
)
