from setuptools import find_packages, setup

package_name = "mmam_experiments"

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
    description="The experiments of the MMAM graph: impulse disturbance rejection, ensembles, graph launcher, "
    "shutdown stress, CI smoke, reproduced documentation tables.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "impulse_experiment = mmam_experiments.impulse_experiment:main",
            "run_graph = mmam_experiments.run_graph:main",
            "stress_shutdown = mmam_experiments.stress_shutdown:main",
            "smoke = mmam_experiments.smoke:main",
            "ensemble = mmam_experiments.ensemble:main",
            "reproduce = mmam_experiments.reproduce:main",
            "demo_summary = mmam_experiments.summary:main",
            "identify_experiment = mmam_experiments.identification:main",
            "base_prbs_study = mmam_experiments.base_prbs_study:main",
            "paper_claims = mmam_experiments.paper_claims:main",
            "bare_graph = mmam_experiments.bare_graph:main",
            "bench = mmam_experiments.bench:main",
            "run_rig = mmam_experiments.rig_run:main",
            "rig_loop = mmam_experiments.rig_loop:main",
            "rejection_bound = mmam_experiments.rejection_bound:main",
            "pareto_tune = mmam_experiments.pareto:main",
            "stroke_aware_grid = mmam_experiments.stroke_aware_grid:main",
            "beyond_table = mmam_experiments.beyond:main",
            "compose = mmam_experiments.compose:main",
            "rig_bench = mmam_experiments.rig_bench:main",
            "step_experiment = mmam_experiments.step_experiment:main",
        ],
    },
)
