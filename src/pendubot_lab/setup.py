from setuptools import find_packages, setup

package_name = 'pendubot_lab'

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
        'Running, recording, viewing and analysing the Pendubot lab: graph starter, parameter '
        'tool, recorder, live view, in-process loop, experiment, figures, benchmarks, soak, '
        'robustness and the scorecard of a balance law.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'start_graph = pendubot_lab.tools.start_graph:main',
            'param_tool = pendubot_lab.tools.param_tool:main',
            'record = pendubot_lab.tools.record:main',
            'experiment = pendubot_lab.tools.experiment:main',
            'bench = pendubot_lab.bench.cli:main',
            'view = pendubot_lab.tools.view:main',
            'soak = pendubot_lab.tools.soak:main',
            'robustness = pendubot_lab.tools.robustness:main',
            'scorecard = pendubot_lab.tools.scorecard:main',
            'foxglove_layout = pendubot_lab.tools.foxglove_layout:main',
            'lab = pendubot_lab.tools.lab:main',
        ],
    },
)
