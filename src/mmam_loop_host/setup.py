from setuptools import find_packages, setup

package_name = "mmam_loop_host"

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
    description="The rig's 2 ms loop in one thread: bridge, estimator and controller cores in-line, ROS as a side channel.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "loop_host = mmam_loop_host.loop_host_node:main",
            "bare_loop = mmam_loop_host.bare_loop:main",
        ],
    },
)
