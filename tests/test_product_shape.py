"""The shape of the product a new user meets: a README that is a manual of at most 15 kB, a
licence that is the one the package declares, package metadata naming what the code imports,
a scripts/ folder of at most five files, results/ as small curated evidence, and documentation
whose links lead somewhere."""
from __future__ import annotations

import re
import subprocess
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _tracked(*paths: str) -> list[str]:
    done = subprocess.run(['git', 'ls-files', '-z', *paths], cwd=REPO, capture_output=True,
                          timeout=60)
    if done.returncode != 0:
        pytest.skip('not a git checkout')  # a source archive: nothing tracked to judge
    return [name for name in done.stdout.decode().split('\0') if name]


def test_the_readme_is_a_manual_of_at_most_15_kb() -> None:
    text = (REPO / 'README.md').read_text(encoding='utf-8')
    assert len(text.encode('utf-8')) <= 15_000
    # Its first screen says what the project is, cites the paper, and how to install it.
    head = text[:3000]
    assert 'Tanev' in head and 'Shimohara' in head and 'GECCO 2008' in head
    assert '## Install' in head and 'make run' in head
    for section in ('## Quick start', '## Executables', '## File formats', '## ROS interface',
                    '## Run it with ROS', '## Watch it', '## Architecture', '## Results',
                    '## Development'):
        assert section in text, section


def test_no_file_of_the_product_speaks_of_sessions() -> None:
    pattern = re.compile(r'\bsession \d+', re.IGNORECASE)
    found = [name for name in _tracked() if not name.endswith(('.png', '.gz', '.mcap'))
             and (REPO / name).is_file()
             and pattern.search((REPO / name).read_text(encoding='utf-8', errors='replace'))]
    assert found == []


def test_every_relative_link_of_the_documentation_leads_to_a_file() -> None:
    # Markdown links a reader clicks on GitHub: a file that left main leaves a dead link.
    link = re.compile(r'\]\(([^)\s]+)\)')
    dead = [f'{name}: {target}' for name in _tracked('*.md')
            for target in link.findall((REPO / name).read_text(encoding='utf-8'))
            if not re.match(r'[a-z]+:', target) and target.split('#')[0]
            and not (REPO / name).parent.joinpath(target.split('#')[0]).exists()]
    assert dead == []


def test_the_licence_is_the_one_the_package_declares() -> None:
    declared = ElementTree.parse(REPO / 'package.xml').getroot().findtext('license')
    assert declared == 'Apache-2.0'
    assert "license='Apache-2.0'" in (REPO / 'setup.py').read_text(encoding='utf-8')
    licence = (REPO / 'LICENSE').read_text(encoding='utf-8')
    assert 'Apache License' in licence and 'Version 2.0' in licence


def test_package_xml_names_every_runtime_requirement_of_setup_py() -> None:
    setup = (REPO / 'setup.py').read_text(encoding='utf-8')
    block = re.search(r'install_requires=\[(.*?)\]', setup, re.DOTALL)
    assert block is not None
    # A name, or a name with an environment marker ('pybullet; python_version < "3.12"').
    required = set(re.findall(r"'([\w-]+)(?:;[^']*)?'", block.group(1))) - {'setuptools'}
    assert {'mujoco', 'cma', 'pybullet', 'rosbags'} <= required
    keys = {element.text for element in
            ElementTree.parse(REPO / 'package.xml').getroot().iter('exec_depend')}
    rosdep = {'pillow': 'pil'}  # rosdep's key where it is not the PyPI name
    missing = [name for name in sorted(required)
               if f'python3-{rosdep.get(name, name)}' not in keys
               and f'python3-{name}-pip' not in keys]
    assert missing == []


def test_scripts_holds_at_most_five_files() -> None:
    assert len(_tracked('scripts')) <= 5


def test_results_are_small_curated_evidence() -> None:
    names = _tracked('results')
    # 11 MB: 9.2 MB at the start of the long path and GP-arm experiments, whose 27 remaining
    # runs commit about 37 KB each (their numbers and a palette diagnostics figure).
    assert sum((REPO / name).stat().st_size for name in names
               if (REPO / name).is_file()) <= 11_000_000
    # No checkpoints, logs or code: the evolver writes those beside a run, outside git. A run
    # still under way keeps its resume bundle (resume.tar.gz) until it finishes.
    kept = [name for name in names
            if re.search(r'(checkpoint[^/]*\.json|\.log|\.py|\.pyc)$', name)]
    assert kept == []


def test_every_readme_trial_of_the_shipped_sidewinder_runs_on_the_open_plane() -> None:
    # The shipped sidewinder is an open-plane gait: in the corridor it ends 15 cm on in 20 s,
    # against 3.3 m in the open, so a README command that ran it there would show a new user
    # nothing working.
    from snakebot_ros.config import TrialConfig
    from snakebot_ros.genome import load_genome
    from snakebot_ros.sim.trial import run_trial
    text = (REPO / 'README.md').read_text(encoding='utf-8').replace('\\\n', ' ')
    commands = [line for line in text.splitlines() if 'sidewinder.json' in line
                and re.search(r'\b(evaluate|analyze|sim_node|launching)\b', line)]
    assert len(commands) >= 6
    for line in commands:
        assert '--scene open' in line or 'scene:=open' in line, line
    genome = load_genome(REPO / 'genomes' / 'sidewinder.json')
    corridor, open_plane = (run_trial(genome, TrialConfig(scene=scene))
                            for scene in ('corridor', 'open'))
    assert open_plane.distance_cm > 10 * max(corridor.distance_cm, 1.0)


def test_the_readme_s_colcon_recipe_pins_what_requirements_txt_pins() -> None:
    pinned = dict(re.findall(r'^([\w.-]+)==([\w.]+)', (REPO / 'requirements.txt').read_text(
        encoding='utf-8'), re.MULTILINE))
    line = next(line for line in (REPO / 'README.md').read_text(encoding='utf-8').splitlines()
                if 'pip install' in line)
    named = dict(re.findall(r'([\w.-]+)==([\w.]+)', line))
    # Jazzy's Python 3.12 has no PyBullet wheel: the recipe runs on MuJoCo and ODE.
    assert {'mujoco', 'rosbags', 'cma', 'rich'} <= set(named)
    assert {name: pinned.get(name) for name in named} == named


def test_docs_ros_jazzy_recipe_is_the_readme_s() -> None:
    # docs/ros.md#jazzy walks the README's recipe further (to the launch file): the same apt
    # packages and the same pins, and the facts of this machine as they are.
    def recipe(text: str) -> str:
        return text.split('```sh\n', 1)[1].split('```', 1)[0].replace('\\\n', ' ')

    readme = (REPO / 'README.md').read_text(encoding='utf-8')
    docs = (REPO / 'docs' / 'ros.md').read_text(encoding='utf-8')
    jazzy = docs[docs.index('<a id="jazzy"></a>'):]
    jazzy = jazzy[:jazzy.index('\n## ', jazzy.index('## ') + 3)]  # to the next section
    readme_recipe = recipe(readme[readme.index('With a system ROS 2 Jazzy'):])
    docs_recipe = recipe(jazzy)

    def words(text: str, start: str) -> set[str]:
        line = next(line for line in text.splitlines() if start in line)
        return set(line.split(start, 1)[1].split('&&', 1)[0].split())

    assert words(docs_recipe, 'apt-get install') == words(readme_recipe, 'apt-get install')
    assert 'python3-dev' in words(docs_recipe, 'apt-get install')
    assert words(docs_recipe, 'pip install') == words(readme_recipe, 'pip install')
    assert 'colcon-common-extensions==0.3.0' in words(docs_recipe, 'pip install')
    flat = ' '.join(jazzy.split())
    assert 'no Python 3.12' not in flat
    assert 'pybullet==3.2.7' in flat and 'setuptools==65.5.0' in flat
