"""Build script of the ament_python package ``wifi6_link_emulator``."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = "wifi6_link_emulator"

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
    description="IEEE 802.11ax latency model, characterisation tool and link emulator node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "link_emulator_node = wifi6_link_emulator.link_emulator_node:main",
            "characterise = wifi6_link_emulator.characterise:main",
        ],
    },
)
