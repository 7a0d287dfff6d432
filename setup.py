"""Packaging for snakebot_ros: an ament_python package that also installs with plain pip."""
from glob import glob

from setuptools import Extension, find_packages, setup

PACKAGE = 'snakebot_ros'

# The ODE engine's world stepper, C over libode (Debian: libode-dev). Optional: without ODE's
# headers the package still installs, and ``--engine ode`` says which package to install.
ODE_STEPPER = Extension(f'{PACKAGE}.physics._odesim', sources=[f'{PACKAGE}/physics/_odesim.c'],
                        libraries=['ode'], extra_compile_args=['-O2', '-std=c99'],
                        optional=True)

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['tests', 'tests.*', 'benchmarks']),
    package_data={PACKAGE: ['data/scenes/*.json', 'data/perturbations/*.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/genomes', glob('genomes/*.json')),
        (f'share/{PACKAGE}/msg_defs', glob('msg_defs/*.msg')),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
    ],
    # PyBullet has no wheel for Python 3.12 (ROS 2 Jazzy's Ubuntu 24.04): there the package
    # runs on MuJoCo and ODE, and PyBullet is one `pip install pybullet` away (docs/ros.md).
    install_requires=['setuptools', 'numpy', 'pybullet; python_version < "3.12"', 'mujoco',
                      'cma', 'rosbags', 'matplotlib', 'pillow', 'rich'],
    # foxglove: --foxglove of sim_node, evaluate and evolver_node (imported only there).
    extras_require={'ray': ['ray[default]'], 'foxglove': ['foxglove-sdk'],
                    'test': ['pytest', 'pytest-xdist', 'ruff', 'mypy']},
    python_requires='>=3.11',
    ext_modules=[ODE_STEPPER],
    zip_safe=False,
    maintainer='snakebot_ros maintainers',
    description='Co-evolved active sensing and sidewinding gaits for a simulated Snakebot, on ROS 2',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            f'evaluate = {PACKAGE}.cli.evaluate:main',
            f'evolver = {PACKAGE}.cli.evolver:main',
            f'analyze = {PACKAGE}.cli.analyze:main',
            f'sim_node = {PACKAGE}.ros.sim_node:main',
            f'controller = {PACKAGE}.ros.controller_node:main',
            f'evolver_node = {PACKAGE}.ros.evolver_node:main',
        ],
    },
)
