from setuptools import find_packages, setup

package_name = "mmam_estimator"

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
    description="Multirate Kalman estimator of the end point from a 2 ms accelerometer and slow landmark vision (Section 5).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "estimator = mmam_estimator.estimator_node:main",
            "kalman_design = mmam_estimator.kalman_design:main",
            "estimate_bag = mmam_estimator.estimate_bag:main",
        ],
    },
)
