"""Open-addressing hash table against a Python dict."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from blindjax.planning import hashtable as ht


@pytest.mark.parametrize("dim", [1, 2, 3, 4, 5, 6, 8])
def test_pack_roundtrip_and_bits(dim):
    bits = ht.key_bits(dim)
    assert ht.max_span(dim) == 2 ** bits - 1
    assert -(-dim // 2) * bits <= 31  # the top bit of a word stays clear: EMPTY is no key
    rng = np.random.default_rng(dim)
    u = rng.integers(0, 2 ** bits, (200, dim)).astype(np.int32)
    u[0] = 0
    u[1] = 2 ** bits - 1
    k0, k1 = ht.pack(jnp.asarray(u))
    assert k0.dtype == jnp.uint32 and k1.dtype == jnp.uint32
    assert np.all(np.asarray(k0) < 2 ** 31) and np.all(np.asarray(k1) < 2 ** 31)
    np.testing.assert_array_equal(np.asarray(ht.unpack(k0, k1, dim)), u)
    keys = set(zip(np.asarray(k0).tolist(), np.asarray(k1).tolist()))
    assert len(keys) == len({tuple(r) for r in u.tolist()})  # injective


def test_documented_span_for_the_robot():
    assert ht.key_bits(6) == 10 and ht.max_span(6) == 1023


def _keys(rng, n, dim=6, span=40):
    u = rng.integers(0, span, (n, dim)).astype(np.int32)
    return u, *ht.pack(jnp.asarray(u))


def _dict_insert(d, u, values, score, mask):
    best = {}
    for i in np.flatnonzero(mask):
        k = tuple(u[i])
        if k not in best or score[i] < score[best[k]]:
            best[k] = i
    for k, i in best.items():
        d[k] = int(values[i])
    return best


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31), size_window=st.sampled_from([(6, 1), (8, 4), (10, 8)]))
def test_insert_lookup_matches_dict(seed, size_window):
    """Batches with in-batch duplicates (min score wins), reinserts and absent keys; tables up
    to 50 % full, so clusters wrap around the end and windows fill up."""
    log_size, window = size_window
    rng = np.random.default_rng(seed)
    size = 2 ** log_size
    table = ht.empty(size)
    ref = {}
    m = 24
    span = max(3, round((size / 2) ** (1 / 6)) + 1)
    batches = 0
    while len(ref) < size // 2 - m and batches < 20:
        u, k0, k1 = _keys(rng, m, span=span)
        values = rng.integers(0, 10 ** 6, m)
        score = rng.permutation(m).astype(np.float32)
        mask = rng.random(m) < 0.9
        table, keep, slot = _insert(table, k0, k1, values, mask, score, window)
        best = _dict_insert(ref, u, values, score, mask)
        keep = np.asarray(keep)
        assert keep.sum() == len(best)
        assert set(np.flatnonzero(keep)) == set(best.values())
        slot = np.asarray(slot)
        assert np.all(slot[keep] >= 0) and len(set(slot[keep])) == keep.sum()
        batches += 1
    stored = np.asarray(table.key0) != ht.EMPTY
    assert stored.sum() == len(ref)
    # Present keys return their value, absent keys -1.
    present = np.array(list(ref.keys()), np.int32)
    got = np.asarray(_lookup(table, *ht.pack(jnp.asarray(present)), window))
    np.testing.assert_array_equal(got, [ref[tuple(k)] for k in present])
    u, k0, k1 = _keys(rng, 64, span=span + 3)
    absent = np.array([tuple(r) not in ref for r in u])
    got = np.asarray(_lookup(table, k0, k1, window))
    assert np.all(got[absent] == -1)


_insert = jax.jit(ht.insert, static_argnums=6)
_lookup = jax.jit(lambda t, a, b, w: ht.lookup(t, a, b, window=w), static_argnums=3)


def test_colliding_home_slots_and_full_windows():
    """Many keys share a home slot: every round has contested claims and full windows."""
    size = 64
    rng = np.random.default_rng(0)
    u = rng.integers(0, 1000, (4000, 2)).astype(np.int32)
    k0, k1 = ht.pack(jnp.asarray(u))
    home = np.asarray(ht.hash_slot(k0, k1, size))
    _, first = np.unique([tuple(r) for r in u], axis=0, return_index=True)
    pick = np.array([i for i in sorted(first) if home[i] in (62, 63)][:30])
    assert len(pick) == 30
    table, slot = ht.find_or_claim(ht.empty(size), k0[pick], k1[pick], jnp.ones(30, bool),
                                   window=2)
    slot = np.asarray(slot)
    assert len(set(slot)) == 30
    # Linear probing from 62 wraps: the 30 keys occupy 62, 63, 0, ..., 27.
    assert set(slot) == set(range(62, 64)) | set(range(28))
    # Finding them again claims nothing new.
    table2, slot2 = ht.find_or_claim(table, k0[pick], k1[pick], jnp.ones(30, bool), window=2)
    np.testing.assert_array_equal(np.asarray(slot2), slot)
    np.testing.assert_array_equal(np.asarray(table2.key0), np.asarray(table.key0))
    # Claimed slots carry no value yet.
    assert np.all(np.asarray(ht.lookup(table, k0[pick], k1[pick])) == -1)


def test_dedupe_min():
    rng = np.random.default_rng(3)
    u = rng.integers(0, 4, (300, 3)).astype(np.int32)
    k0, k1 = ht.pack(jnp.asarray(u))
    score = rng.integers(0, 5, 300).astype(np.float32)  # ties: lowest index wins
    mask = rng.random(300) < 0.8
    keep = np.asarray(ht.dedupe_min(k0, k1, jnp.asarray(score), jnp.asarray(mask)))
    best = {}
    for i in np.flatnonzero(mask):
        k = tuple(u[i])
        if k not in best or score[i] < score[best[k]]:
            best[k] = i
    np.testing.assert_array_equal(np.flatnonzero(keep), sorted(best.values()))


def test_batched_tables_equal_single_tables():
    """Leading batch dims: one table per row, the probe loop shared across the batch."""
    rng = np.random.default_rng(7)
    n_tab, m, size = 3, 40, 128
    u = rng.integers(0, 5, (n_tab, m, 6)).astype(np.int32)
    k0, k1 = ht.pack(jnp.asarray(u))
    values = rng.integers(0, 100, (n_tab, m))
    mask = jnp.asarray(rng.random((n_tab, m)) < 0.7)
    tables = jax.tree.map(lambda x: jnp.stack([x] * n_tab), ht.empty(size))
    tb, keep_b, slot_b = ht.insert(tables, k0, k1, values, mask)
    for i in range(n_tab):
        t1, keep1, slot1 = ht.insert(ht.empty(size), k0[i], k1[i], values[i], mask[i])
        np.testing.assert_array_equal(np.asarray(keep_b[i]), np.asarray(keep1))
        np.testing.assert_array_equal(np.asarray(slot_b[i]), np.asarray(slot1))
        for f in ("key0", "key1", "value"):
            np.testing.assert_array_equal(np.asarray(getattr(tb, f)[i]),
                                          np.asarray(getattr(t1, f)))
    got = ht.lookup(tb, k0, k1)
    assert got.shape == (n_tab, m)


def test_empty_requires_power_of_two():
    with pytest.raises(ValueError, match="power of two"):
        ht.empty(100)


def test_find_or_claim_resolves_in_batch_copies():
    """Copies of a key in one batch get one slot, and exactly one copy is its claimant."""
    rng = np.random.default_rng(11)
    size = 64
    distinct = rng.integers(0, 50, (20, 3)).astype(np.int32)
    rows = rng.integers(0, 20, 200)
    u = distinct[rows]
    k0, k1 = ht.pack(jnp.asarray(u))
    mask = jnp.asarray(rng.random(200) < 0.9)
    table, slot = ht.find_or_claim(ht.empty(size), k0, k1, mask, window=2)
    slot, mask = np.asarray(slot), np.asarray(mask)
    owner = np.asarray(ht.claimed_by(table.value[jnp.maximum(jnp.asarray(slot), 0)]))
    for key in {tuple(r) for r in u[mask]}:
        copies = np.flatnonzero(mask & np.all(u == key, axis=1))
        assert len(set(slot[copies])) == 1
        assert owner[copies[0]] in copies  # the claimant is one of the copies
    assert np.all(slot[~mask] == -1)
    assert (np.asarray(table.key0) != ht.EMPTY).sum() == len({tuple(r) for r in u[mask]})
