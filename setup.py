from glob import glob

from setuptools import find_packages, setup

package_name = 'cyclist_state_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['models/*.pt', 'models/*.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='cyclist_state_ros developers',
    maintainer_email='dev@cyclist-state.invalid',
    description='Cyclist wheel detection, ellipse fitting, state estimation and collision warnings.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'cyclist-state = cyclist_state_ros.cli:main',
            'wheel_detector = cyclist_state_ros.nodes.wheel_detector:main',
            'ellipse_fitter = cyclist_state_ros.nodes.ellipse_fitter:main',
            'collision_predictor = cyclist_state_ros.nodes.collision_predictor:main',
            'debug_overlay = cyclist_state_ros.nodes.debug_overlay:main',
        ],
    },
)
