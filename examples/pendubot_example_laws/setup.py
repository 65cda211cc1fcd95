from setuptools import find_packages, setup

package_name = 'pendubot_example_laws'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Pendubot lab emulator maintainers',
    maintainer_email='pendubot-lab@example.org',
    description=(
        'An example balance law for the Pendubot lab in a package of its own: LQR with '
        'integral action on the q1 error.'
    ),
    license='Apache-2.0',
    entry_points={
        # The lab finds a balance law by its name in this group: `--law lqr_integral`,
        # the controller's integrator_mode parameter, SupervisorSettings.integrator_mode.
        'pendubot_controller.laws': [
            'lqr_integral = pendubot_example_laws.lqr_integral:LqrIntegralLaw',
        ],
    },
)
