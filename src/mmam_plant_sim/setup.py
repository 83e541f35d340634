from setuptools import find_packages, setup

package_name = "mmam_plant_sim"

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
    description="Simulator of the flexible beam, MMAM proof-mass actuator and slide base (Section 3), "
    "with accelerometer and landmark-vision sensor nodes.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "plant = mmam_plant_sim.plant_node:main",
            "accelerometer = mmam_plant_sim.accelerometer_node:main",
            "vision = mmam_plant_sim.vision_node:main",
            "beam_view = mmam_plant_sim.beam_view_node:main",
            "modal_analysis = mmam_plant_sim.modal_analysis:main",
            "frequency_response = mmam_plant_sim.frequency_response:main",
        ],
    },
)
