"""ament_python setup for accel_selfcal."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'accel_selfcal'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/bags', glob('bags/README.md')),
        *[('share/' + package_name + '/' + d, glob(d + '/*'))
          for d in sorted(glob('bags/*/')) for d in [d.rstrip('/')]],
    ],
    # Runtime dependencies come from package.xml (rosdep) or requirements.txt (pip route);
    # install_requires stays empty so a colcon build against apt ROS is not broken.
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='accel_selfcal developers',
    maintainer_email='accel-selfcal@example.org',
    description='Automatic self-calibration of body-worn triaxial accelerometers '
                '(Gietzelt et al. 2008) with a ZSTAR serial driver for ROS 2 Jazzy.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'zstar_driver = accel_selfcal.ros.driver_node:main',
            'zstar_emulator = accel_selfcal.zstar.emulator:main',
            'calibrator = accel_selfcal.ros.calibrator_node:main',
            'accel-selfcal = accel_selfcal.cli:main',
        ],
    },
)
