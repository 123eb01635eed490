"""Build script of the ament_python package ``wifi_nmpc_common``."""

from setuptools import find_packages, setup

PACKAGE_NAME = "wifi_nmpc_common"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
        (f"share/{PACKAGE_NAME}/config", ["config/fastdds_loopback.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="wifi-nmpc developers",
    maintainer_email="dev@wifi-nmpc.invalid",
    description="Shared definitions of wifi-nmpc: errors, validation, seeds, processes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [],
    },
)
