from setuptools import find_packages, setup

package_name = "puma_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", ["../../config/sim.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="minjerk developers",
    maintainer_email="dev@minjerk.invalid",
    description="PyBullet simulator of any serial arm of a robot file (default the PUMA 560) with actuator effects",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [
        "puma_sim = puma_sim.node:main",
        "puma_sim_intake = puma_sim.intake:main",
    ]},
)
