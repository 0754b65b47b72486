import glob

from setuptools import find_packages, setup

package_name = "puma_description"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/urdf", glob.glob("urdf/*.urdf")),
        # The suite's one config directory lives at the workspace root.
        ("share/" + package_name + "/config", glob.glob("../../config/*.yaml") + glob.glob("../../config/*.xml")),
        ("share/" + package_name + "/config/robots", glob.glob("../../config/robots/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="minjerk developers",
    maintainer_email="dev@minjerk.invalid",
    description="PUMA 560 parameter table loader and URDF",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [
        "generate_urdf = puma_description.generate_urdf:main",
    ]},
)
