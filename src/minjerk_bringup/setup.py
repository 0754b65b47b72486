from setuptools import find_packages, setup

package_name = "minjerk_bringup"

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
    maintainer="minjerk developers",
    maintainer_email="dev@minjerk.invalid",
    description="The minjerk command line and launch-less bringup",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [
        "minjerk = minjerk_bringup.cli:main",
    ]},
)
