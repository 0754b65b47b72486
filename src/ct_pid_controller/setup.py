from setuptools import find_packages, setup

package_name = "ct_pid_controller"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", ["../../config/controller.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="minjerk developers",
    maintainer_email="dev@minjerk.invalid",
    description="Computed-torque PID joint controller for the PUMA 560",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [
        "ct_pid_controller = ct_pid_controller.node:main",
        "ct_pid_controller_intake = ct_pid_controller.intake:main",
    ]},
)
