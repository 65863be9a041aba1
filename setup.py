"""Build entry for mrig_sim (ament_python conventions; `colcon build` and `pip install`)."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'mrig_sim'

setup(
    name=package_name,
    # Keep in step with package.xml and mrig_sim/__init__.py (test/test_packaging.py checks).
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.*'))),
    ],
    # rclpy and the message packages come from ROS (apt) or the ros-jazzy-* wheels
    # (requirements.txt); they are not PyPI requirements of this distribution.
    install_requires=[
        'numpy',
        'scipy',
        'pyyaml',
        'matplotlib',
        'mcap',
        'rosbags',
        'tqdm',
    ],
    extras_require={
        # `colcon test` runs pytest only when this extra lists it.
        'test': ['pytest', 'sympy', 'mcap-ros2-support'],
    },
    zip_safe=True,
    maintainer='mrig_sim maintainers',
    maintainer_email='mrig-sim@example.org',
    description='Virtual MEMS rate-integrating gyroscope with a ROS 2 interface',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'mrig-sim = mrig_sim.cli.main:main',
            'mrig_gyro_node = mrig_sim.node.main:main',
        ],
    },
)
