"""Gene pools: seeding, random genes, validation, save/load and describe."""

from __future__ import annotations

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.policy.genes import (
    check_pool, describe, empty_pool, load_pool, naive_alpha, sample_alpha, save_pool, seed_naive,
)
from dataclasses import replace

NAMES = ["vision[0,0]", "vision[0,1]", "naive[forward]", "naive[left]", "naive[right]", "obstacle[ahead]"]
SPEC = {"preset": "test", "n": len(NAMES), "H": 1, "W": 2, "radius": 5}


def _pool(P=2, G=6):
    return seed_naive(empty_pool(P, G, SPEC), NAMES)


def test_seed_naive_is_one_hot():
    pool = _pool()
    assert torch.equal(pool.alpha[0, :3], naive_alpha(NAMES))
    assert pool.action[0, :3].tolist() == [0, 1, 2]
    assert pool.alive[:, :3].all() and not pool.alive[:, 3:].any()
    assert pool.active[:, :3].all()
    check_pool(pool, n=len(NAMES))


def test_sample_alpha_is_sparse_seeded_and_nonzero():
    g1 = torch.Generator().manual_seed(3)
    g2 = torch.Generator().manual_seed(3)
    a = sample_alpha(g1, 50, 6, n_terms=2)
    b = sample_alpha(g2, 50, 6, n_terms=2)
    assert torch.equal(a, b)
    assert ((a != 0).sum(1) == 2).all()
    allowed = torch.tensor([False, False, True, True, True, False])
    c = sample_alpha(torch.Generator().manual_seed(0), 30, 6, n_terms=5, allowed=allowed)
    assert (c[:, ~allowed] == 0).all() and ((c != 0).sum(1) == 3).all()


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda p: replace(p, alpha=p.alpha.index_put((torch.tensor([0]), torch.tensor([0])), torch.zeros(6))), "alpha"),
        (lambda p: replace(p, alpha=p.alpha.index_put((torch.tensor([0]), torch.tensor([1]), torch.tensor([0])), torch.tensor(float("nan")))), "alpha"),
        (lambda p: replace(p, weight=p.weight.index_put((torch.tensor([1]), torch.tensor([2])), torch.tensor(float("inf")))), "weight"),
        (lambda p: replace(p, action=p.action.index_put((torch.tensor([0]), torch.tensor([0])), torch.tensor(3))), "action"),
    ],
)
def test_bad_genes_name_the_field(change, field):
    with pytest.raises(ConfigError, match=field):
        check_pool(change(_pool()))


def test_pool_n_must_match():
    with pytest.raises(ConfigError, match="n = 6"):
        check_pool(_pool(), n=7)


def test_save_load_round_trip(tmp_path):
    pool = _pool()
    pool = replace(pool, weight=torch.rand(2, 6))
    path = save_pool(pool, tmp_path / "p.pt")
    back = load_pool(path)
    for k, v in pool.state_dict().items():
        if k == "spec":
            assert back.spec == v
        else:
            assert torch.equal(getattr(back, k), v)
    assert not list(tmp_path.glob(".*tmp"))  # atomic write leaves no temp file


def test_load_bad_files(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(ConfigError, match="cannot read"):
        load_pool(bad)
    good = save_pool(_pool(), tmp_path / "good.pt")
    data = good.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(ConfigError, match="cannot read"):
        load_pool(tmp_path / "trunc.pt")
    with pytest.raises(ConfigError, match="no such pool file"):
        load_pool(tmp_path / "missing.pt")
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(ConfigError, match="not a torchnav pool file"):
        load_pool(tmp_path / "other.pt")


def test_describe_format():
    pool = _pool(P=1)
    alpha = pool.alpha.clone()
    alpha[0, 3] = torch.tensor([0.0, 0.3, 0.0, 0.0, -0.1, 0.6])
    pool = replace(
        pool,
        alpha=alpha,
        action=pool.action.index_put((torch.tensor([0]), torch.tensor([3])), torch.tensor(2)),
        weight=torch.tensor([[1.0, 0.5, 0.25, 3.41, 0, 0]]),
        alive=torch.tensor([[True, True, True, True, False, False]]),
    )
    text = describe(pool, NAMES, k=2, age=torch.tensor([[5, 5, 5, 1200, 0, 0]]))
    lines = text.splitlines()
    assert lines[0] == "IF 0.60 obstacle[ahead] + 0.30 vision[0,1] - 0.10 naive[right] THEN right   (w = 3.41, age 1,200, incubating)"
    assert lines[1] == "IF 1.00 naive[forward] THEN forward   (w = 1.00, age 5, active)"
    assert "more" in describe(pool, NAMES, k=1, terms=2)
    # without a learner's ages (a pool file), no age
    assert describe(pool, NAMES, k=1).splitlines()[0].endswith("(w = 3.41, incubating)")


def test_pool_from_another_predicate_set_is_refused(tmp_path):
    from torchnav.policy.genes import naive_pool
    from torchnav.policy.predicates import predicate_set

    paper = predicate_set("paper", 10, 10)
    path = save_pool(naive_pool(paper), tmp_path / "paper.pt")
    assert load_pool(path, paper).shape[2] == paper.n
    for other in (predicate_set("paper+predictive", 10, 10), predicate_set("paper", 12, 10)):
        with pytest.raises(ConfigError, match="spec"):
            load_pool(path, other)


def test_transfer_pool_keeps_shared_predicates_by_name():
    from torchnav.policy.genes import transfer_pool
    from torchnav.policy.predicates import predicate_set

    small, big = predicate_set("paper", 4, 5), predicate_set("paper", 6, 7)
    pool = seed_naive(empty_pool(1, 5, small.spec()), small.names)
    alpha = pool.alpha.clone()
    alpha[0, 3, small.index("vision[3,4]")] = 0.5
    alpha[0, 3, small.index("obstacle[left]")] = -0.25
    alpha[0, 4, small.index("position.x[4]")] = 1.0
    pool = replace(pool, alpha=alpha, alive=torch.ones(1, 5, dtype=torch.bool))
    out = transfer_pool(pool, small.names, big)
    assert out.shape == (1, 5, big.n) and out.spec == big.spec()
    assert float(out.alpha[0, 3, big.index("vision[3,4]")]) == 0.5
    assert float(out.alpha[0, 3, big.index("obstacle[left]")]) == -0.25
    assert float(out.alpha[0, 0, big.index("naive[forward]")]) == 1.0
    # back to the small set: everything it names survives, and nothing else is invented
    back = transfer_pool(out, big.names, small)
    assert torch.equal(back.alpha, pool.alpha)
    tiny = predicate_set("paper", 2, 2)
    gone = transfer_pool(pool, small.names, tiny)  # vision[3,4] and position.x[4] do not exist there
    assert bool(gone.alive[0, 3]) and not bool(gone.alive[0, 4])
