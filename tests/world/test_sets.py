"""Domain sets (:mod:`torchnav.world.sets`): a table's maps (generated floors by seed and start, or map
files), the common shape by hand, a run's two sets and their shape without generating, the refusals."""

from __future__ import annotations

import pytest

from torchnav.errors import ConfigError
from torchnav.world.maps import parse_ascii, write_movingai
from torchnav.world.office import office
from torchnav.world.sets import DomainsConfig, common_shape, load_sets, sets_shape


def test_a_table_gives_its_generated_floors_or_its_map_files(tmp_path):
    four = DomainsConfig(n=1, seed=3, start=3, height=30, width=40).load()
    assert len(four) == 1 and four[0] == office(n=4, seed=3, height=30, width=40)[3]  # the fourth map alone
    assert DomainsConfig(n=0).load() == []
    write_movingai(parse_ascii("S..\n..G", name="tiny"), tmp_path / "tiny.map")
    (got,) = DomainsConfig(n=5, paths=(str(tmp_path),)).load()  # paths win over n
    assert got.shape == (2, 3) and (got.start, got.goal) == ((0, 0), (1, 2))


def test_the_common_shape_is_the_largest_rows_and_columns():
    doms = [parse_ascii("S....G"), parse_ascii("S\n.\n.\nG")]  # 1 x 6 and 4 x 1
    assert common_shape(doms) == (4, 6)
    assert common_shape(doms, at_least=(5, 2)) == (5, 6)


def test_a_runs_sets_and_their_shape_without_generating_them(tmp_path):
    train, held = DomainsConfig(n=2, height=30, width=20), DomainsConfig(n=1, seed=1, height=20, width=40)
    assert sets_shape(train, held) == (30, 40)
    t, h, shape = load_sets(train, held)
    assert (len(t), len(h), shape) == (2, 1, (30, 40))
    assert sets_shape(train, DomainsConfig(n=0, height=99, width=99)) == (30, 20)  # an empty set has no size
    write_movingai(parse_ascii("S..\n..G"), tmp_path / "m.map")
    assert sets_shape(DomainsConfig(paths=(str(tmp_path / "m.map"),)), DomainsConfig(n=0)) == (2, 3)
    with pytest.raises(ConfigError, match="train_domains: no training domains"):
        load_sets(DomainsConfig(n=0), held)


@pytest.mark.parametrize("field, value", [("n", -1), ("start", -2), ("height", -5)])
def test_a_negative_count_or_size_is_refused_naming_its_field(field, value):
    with pytest.raises(ConfigError) as e:
        DomainsConfig(**{field: value})
    assert field in str(e.value) and "\n" not in str(e.value)
