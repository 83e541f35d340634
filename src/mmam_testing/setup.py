from setuptools import find_packages, setup

package_name = "mmam_testing"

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
    description="Test-only helpers of the mmam workspace: the graph harness and the shared pytest fixtures.",
    license="Apache-2.0",
    tests_require=["pytest"],
)
