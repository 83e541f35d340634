from setuptools import find_packages, setup

package_name = "mmam_bag"

setup(
    name=package_name,
    version="0.5.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mmam developers",
    maintainer_email="mmam-dev@example.com",
    description="Crash-safe rosbag2 recorder, deterministic lockstep player and checked reader for the MMAM graph.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "recorder = mmam_bag.recorder_node:main",
            "player = mmam_bag.player_node:main",
            "bag_check = mmam_bag.bag_check:main",
        ],
    },
)
