from setuptools import setup

package_name = "minjerk_integration_tests"

setup(
    name=package_name,
    version="0.1.0",
    packages=[],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="minjerk developers",
    maintainer_email="dev@minjerk.invalid",
    description="Launch-less integration tests of the minjerk suite",
    license="Apache-2.0",
    tests_require=["pytest"],
)
