from setuptools import find_packages, setup

package_name = 'pendubot_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # The shipped policy files (the law sac_balance runs policies/sac_balance.npz).
    package_data={package_name: ['policies/*.npz']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Pendubot lab emulator maintainers',
    maintainer_email='pendubot-lab@example.org',
    description=(
        'Pendubot swing-up and balance supervisor and its node: linear, integral, conditional '
        'integrator.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'pendubot_controller = pendubot_controller.controller_node:main',
            'controller_host = pendubot_controller.controller_host:main',
        ],
        # The balance laws, found by name (docs/controllers.md); a user's package
        # registers its own in the same group.
        'pendubot_controller.laws': [
            'none = pendubot_controller.laws:NoneLaw',
            'integral = pendubot_controller.laws:IntegralLaw',
            'conditional = pendubot_controller.laws:ConditionalLaw',
            'policy = pendubot_controller.policy_law:PolicyLaw',
            'sac_balance = pendubot_controller.policy_law:SacBalanceLaw',
        ],
        # The swing-ups, found by name (docs/swing-up.md#your-own-swing-up).
        'pendubot_controller.swing_ups': [
            'pfl = pendubot_controller.swing_up.pfl:PflStrategy',
            'energy = pendubot_controller.swing_up.energy:EnergyStrategy',
        ],
    },
)
