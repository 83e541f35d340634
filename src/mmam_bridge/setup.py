from setuptools import find_packages, setup

package_name = "mmam_bridge"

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
    description="Hardware bridge of the MMAM graph: frame protocol, bridge node, rig emulator, frame log replay.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "bridge = mmam_bridge.bridge_node:main",
            "rig_emulator = mmam_bridge.rig_emulator:main",
            "replay_frames = mmam_bridge.frame_log:main",
            "calibrate = mmam_bridge.calibrate:main",
            "camera_vision = mmam_bridge.camera_vision_node:main",
            "camera_emulator = mmam_bridge.camera_emulator_node:main",
        ],
    },
)
