"""ament_python package for the DLR hand control stack (nodes, cores, config)."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'dlr_hand_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['dlr_hand_control', 'dlr_hand_control.*',
                                    'dlr_hand_sim', 'dlr_hand_sim.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.csv')),
        ('share/' + package_name + '/config/glove_profiles', glob('config/glove_profiles/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='dlr_hand_control maintainers',
    maintainer_email='maintainers@dlr-hand-control.org',
    description='Parallel torque/position control stack of the DLR four-finger hand, emulated.',
    license='Apache-2.0',
    python_requires='>=3.11',
    entry_points={
        'console_scripts': [
            'dlr-hand = dlr_hand_control.cli:main',
            'hand_sim = dlr_hand_sim.hand_sim:main',
            'joint_controller = dlr_hand_control.joint_controller:main',
            'glove_bridge = dlr_hand_control.glove_bridge:main',
            'glove_publisher = dlr_hand_sim.glove_publisher:main',
            'bag_recorder = dlr_hand_control.bag_recorder:main',
            'bag_player = dlr_hand_control.bag_player:main',
        ],
    },
)
