from setuptools import find_packages, setup

package_name = "mmam_experiments"

setup(
    name=package_name,
    version="0.1.0",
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
            "impulse_experiment = mmam_experiments.runners.impulse_experiment:main",
            "run_graph = mmam_experiments.runners.run_graph:main",
            "stress_shutdown = mmam_experiments.checks.stress_shutdown:main",
            "smoke = mmam_experiments.checks.smoke:main",
            "ensemble = mmam_experiments.studies.ensemble:main",
            "reproduce = mmam_experiments.reports.reproduce:main",
            "demo_summary = mmam_experiments.reports.demo_summary:main",
            "identify_experiment = mmam_experiments.studies.identify_experiment:main",
            "base_prbs_study = mmam_experiments.studies.base_prbs_study:main",
            "paper_claims = mmam_experiments.reports.paper_claims:main",
            "bare_graph = mmam_experiments.runners.bare_graph:main",
            "bench = mmam_experiments.checks.bench:main",
            "run_rig = mmam_experiments.runners.run_rig:main",
            "rig_loop = mmam_experiments.runners.rig_loop:main",
            "rejection_bound = mmam_experiments.studies.rejection_bound:main",
            "pareto_tune = mmam_experiments.studies.pareto_tune:main",
            "stroke_aware_grid = mmam_experiments.studies.stroke_aware_grid:main",
            "beyond_table = mmam_experiments.reports.beyond_table:main",
            "compose = mmam_experiments.runners.compose:main",
            "rig_bench = mmam_experiments.checks.rig_bench:main",
            "step_experiment = mmam_experiments.studies.step_experiment:main",
        ],
    },
)
