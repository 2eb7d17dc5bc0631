"""The repository's docs stand on their own: no links out of the clone, none broken."""
import pathlib
import re

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
DOCS = sorted((REPO / 'docs').glob('*.md')) + [REPO / 'bags' / 'README.md']
LINK = re.compile(r'\]\(([^)#\s]+)(?:#[^)]*)?\)')


@pytest.mark.parametrize('doc', DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_no_reference_outside_the_repository(doc):
    text = doc.read_text(encoding='utf-8')
    assert '../shared' not in text and '/work/shared' not in text, doc
    for target in LINK.findall(text):
        if '://' in target:
            continue
        path = (doc.parent / target).resolve()
        assert REPO in path.parents or path == REPO, f'{doc.name}: {target} leaves the clone'
        assert path.exists(), f'{doc.name}: {target} does not exist'


def test_contract_and_protocol_are_in_docs():
    for name in ('interfaces.md', 'protocol.md'):
        assert (REPO / 'docs' / name).is_file()


def test_every_module_has_its_line_in_the_architecture_file_list():
    """docs/architecture.md's "Every file, one purpose" names every module of the package
    (tools/ by its one line), so a newcomer finds each concept's file there."""
    doc = (REPO / 'docs' / 'architecture.md').read_text()
    block = doc.split('## Every file, one purpose')[1].split('```')[1]
    listed = set(re.findall(r'([A-Za-z_0-9]+\.py)\b', block))
    missing = [str(p.relative_to(REPO)) for p in sorted((REPO / 'accel_selfcal').rglob('*.py'))
               if p.name != '__init__.py' and p.parent.name != 'tools'
               and p.name not in listed]
    assert not missing, f'not in docs/architecture.md: {missing}'
