from setuptools import find_packages, setup

package_name = "mmam_ident"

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
    description="PRBS identification experiments and ARX/ARMAX/OE identification of the rig's unmeasured parameters (Section 4).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "prbs = mmam_ident.prbs_node:main",
            "identify = mmam_ident.identify:main",
        ],
    },
)
