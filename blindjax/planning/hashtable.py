"""Fixed-capacity open-addressing hash table (linear probing) for packed lattice keys, in JAX.

Keys: a lattice offset u = z - z_min (D non-negative ints) packed into two uint32 words,
`ceil(D / 2)` coordinates per word with `key_bits(D) = 31 // ceil(D / 2)` bits each, so the top
bit of a word is never set and `EMPTY = 0xFFFFFFFF` cannot be a key. For D = 5, 6 that is 10 bits:
each joint may span at most 1024 vertices (`max_span(D) = 1023 = z_max - z_min`); D = 3, 4 get
15 bits and D <= 2 31 bits. `Lattice.create` checks the span.

Slots: `size` (a power of two) slots hold `key0`, `key1` and an int32 `value`; a value < 0 means
"key present, no value yet" (a claimed slot). Nothing is ever deleted.

Batched insertion (`find_or_claim`) probes in rounds: each pending key reads a window of
`window` consecutive slots from its probe position, stops at its key (found) or at the first
empty slot, where it claims the slot (several keys claiming one slot: the lowest lane wins,
through a scatter-max of the negative code -2 - lane into `value`); losers restart at that slot
and keys whose window was full move one window on. Copies of one key in a batch follow the same
probe sequence, so the copies that lose a claim find the winner's key next round: all copies get
the same slot and exactly one (`claimed_by`) claimed it. The
rounds run in one `lax.while_loop` whose predicate is reduced over the whole batch of tables, so
under a leading batch of tables (B, size) no per-lane loop masking copies the tables.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

EMPTY = np.uint32(0xFFFFFFFF)
_INT_MIN = np.int32(np.iinfo(np.int32).min)


def _per_word(dim: int) -> int:
    return -(-dim // 2)


def key_bits(dim: int) -> int:
    """Bits per coordinate in the two-word key of a D-dim lattice offset."""
    return 31 // _per_word(dim)


def max_span(dim: int) -> int:
    """Largest allowed z_max - z_min per joint (2**key_bits - 1)."""
    return 2 ** key_bits(dim) - 1


def pack(u) -> tuple[jax.Array, jax.Array]:
    """(..., D) int offsets in [0, 2**key_bits(D)) -> (key0, key1) (...,) uint32."""
    dim = u.shape[-1]
    per, bits = _per_word(dim), key_bits(dim)
    u = jnp.asarray(u).astype(jnp.uint32)
    words = []
    for w in range(2):
        word = jnp.zeros(u.shape[:-1], jnp.uint32)
        for c in range(w * per, min((w + 1) * per, dim)):
            word = word | (u[..., c] << np.uint32(bits * (c - w * per)))
        words.append(word)
    return words[0], words[1]


def unpack(key0, key1, dim: int) -> jax.Array:
    """(key0, key1) (...,) uint32 -> (..., D) int32 offsets (inverse of `pack`)."""
    per, bits = _per_word(dim), key_bits(dim)
    mask = np.uint32(2 ** bits - 1)
    cols = []
    for c in range(dim):
        word = key0 if c < per else key1
        cols.append((word >> np.uint32(bits * (c % per))) & mask)
    return jnp.stack(cols, axis=-1).astype(jnp.int32)


def hash_slot(key0, key1, size: int) -> jax.Array:
    """Home slot (...,) int32 in [0, size) of each key (murmur3 finaliser of a two-word mix)."""
    h = key0 * np.uint32(0x9E3779B1) ^ (key1 + np.uint32(0x7F4A7C15)) * np.uint32(0x85EBCA77)
    h = h ^ (h >> np.uint32(16))
    h = h * np.uint32(0x85EBCA6B)
    h = h ^ (h >> np.uint32(13))
    h = h * np.uint32(0xC2B2AE35)
    h = h ^ (h >> np.uint32(16))
    return (h & np.uint32(size - 1)).astype(jnp.int32)


@flax.struct.dataclass(frozen=True)
class HashTable:
    """Open-addressing table; fields may carry leading batch dims (one table per scene).

    Fields:
      key0: (size,) uint32 first key word, EMPTY in free slots.
      key1: (size,) uint32 second key word.
      value: (size,) int32 stored value; < 0 where free or claimed without a value.
    """

    key0: jax.Array
    key1: jax.Array
    value: jax.Array

    @property
    def size(self) -> int:
        """Number of slots (a power of two)."""
        return int(self.key0.shape[-1])


def empty(size: int) -> HashTable:
    """A table of `size` free slots (size a power of two)."""
    if size < 1 or size & (size - 1):
        raise ValueError(f"hash table size must be a power of two, got {size}")
    return HashTable(jnp.full((size,), EMPTY, jnp.uint32), jnp.full((size,), EMPTY, jnp.uint32),
                     jnp.full((size,), -1, jnp.int32))


def dedupe_min(key0, key1, score, mask) -> jax.Array:
    """(M,) keys, score, mask -> (M,) bool keep: one True per distinct masked key, at its entry
    of lowest score (ties: lowest index). Sort-unique, O(M log M). Vmappable."""
    m = key0.shape[-1]
    k0 = jnp.where(mask, key0, EMPTY)
    k1 = jnp.where(mask, key1, EMPTY)
    sc = jnp.where(mask, score, jnp.asarray(jnp.inf if jnp.issubdtype(score.dtype, jnp.floating)
                                            else jnp.iinfo(score.dtype).max, score.dtype))
    idx = jnp.arange(m, dtype=jnp.int32)
    k0s, k1s, _, idxs = jax.lax.sort((k0, k1, sc, idx), num_keys=3, is_stable=True)
    first = jnp.ones((m,), bool)
    first = first.at[1:].set((k0s[1:] != k0s[:-1]) | (k1s[1:] != k1s[:-1]))
    keep_sorted = first & mask[idxs]
    return jnp.zeros((m,), bool).at[idxs].set(keep_sorted)


def _probe_window(table_k0, table_k1, k0, k1, pos, window: int):
    """First stop (own key or empty slot) in each key's window starting at pos (M,)."""
    size = table_k0.shape[-1]
    slots = (pos[:, None] + jnp.arange(window, dtype=jnp.int32)) & (size - 1)
    w0 = table_k0[slots]
    w1 = table_k1[slots]
    match = (w0 == k0[:, None]) & (w1 == k1[:, None])
    free = w0 == EMPTY
    stop = match | free
    first = jnp.argmax(stop, axis=1)
    rows = jnp.arange(k0.shape[0])
    return slots[rows, first], jnp.any(stop, axis=1), match[rows, first]


def _claim_round(table: HashTable, k0, k1, pos, pending, window: int):
    """One probing/claiming round for a single table. Returns (table, pos, pending, slot_or_-1)."""
    size = table.size
    m = k0.shape[0]
    hit, stopped, matched = _probe_window(table.key0, table.key1, k0, k1, pos, window)
    found = pending & stopped & matched
    want = pending & stopped & ~matched
    code = -2 - jnp.arange(m, dtype=jnp.int32)
    tgt = jnp.where(want, hit, size)
    value = table.value.at[tgt].set(_INT_MIN, mode="drop")
    value = value.at[tgt].max(code, mode="drop")
    won = want & (value[hit] == code)
    put = jnp.where(won, hit, size)
    table = HashTable(table.key0.at[put].set(k0, mode="drop"),
                      table.key1.at[put].set(k1, mode="drop"), value)
    done = found | won
    # Losers restart at the slot a winner just took; full windows move on by one window.
    pos = jnp.where(pending & ~stopped, (pos + window) & (size - 1), jnp.where(want, hit, pos))
    return table, pos, pending & ~done, jnp.where(done, hit, -1)


def find_or_claim(table: HashTable, key0, key1, mask, window: int = 8):
    """Find each masked key's slot, claiming a free slot for keys not yet stored.

    table leaves (..., size), keys and mask (..., M) with the same leading batch dims; masked
    keys may repeat within a row (all copies get one slot). The table must have room (fewer
    than size keys after the insertion). Returns (table, slot (..., M) int32, -1 where
    unmasked). A new key's slot holds the claim code -2 - lane of the copy that claimed it
    (`claimed_by(value[slot])`) until the caller stores a value there.
    """
    batch = key0.shape[:-1]
    m = key0.shape[-1]
    size = table.size
    flat = jax.tree.map(lambda x: x.reshape((-1, size)), table)
    k0 = key0.reshape((-1, m))
    k1 = key1.reshape((-1, m))
    pending = mask.reshape((-1, m))
    pos = hash_slot(k0, k1, size)
    slot = jnp.full(k0.shape, -1, jnp.int32)
    step = jax.vmap(lambda t, a, b, p, q: _claim_round(t, a, b, p, q, window))

    def cond(carry):
        return jnp.any(carry[2])

    def body(carry):
        tab, pos, pend, slot = carry
        tab, pos, pend, hit = step(tab, k0, k1, pos, pend)
        return tab, pos, pend, jnp.where(hit >= 0, hit, slot)

    flat, _, _, slot = jax.lax.while_loop(cond, body, (flat, pos, pending, slot))
    table = jax.tree.map(lambda x: x.reshape(batch + (size,)), flat)
    return table, slot.reshape(batch + (m,))


def claimed_by(value) -> jax.Array:
    """Lane that claimed a slot, from the slot's value after `find_or_claim`; -1 if none."""
    return jnp.where(value <= -2, -2 - value, -1)


def lookup(table: HashTable, key0, key1, mask=None, window: int = 8) -> jax.Array:
    """Stored value (..., M) int32 of each key, -1 where absent, valueless or unmasked.

    Same batching as `find_or_claim`; read-only.
    """
    batch = key0.shape[:-1]
    m = key0.shape[-1]
    size = table.size
    tk0 = table.key0.reshape((-1, size))
    tk1 = table.key1.reshape((-1, size))
    tv = table.value.reshape((-1, size))
    k0 = key0.reshape((-1, m))
    k1 = key1.reshape((-1, m))
    pending = jnp.ones(k0.shape, bool) if mask is None else mask.reshape((-1, m))
    pos = hash_slot(k0, k1, size)
    out = jnp.full(k0.shape, -1, jnp.int32)
    probe = jax.vmap(lambda a, b, c, d, p: _probe_window(a, b, c, d, p, window))

    def cond(carry):
        return jnp.any(carry[1])

    def body(carry):
        pos, pend, out = carry
        hit, stopped, matched = probe(tk0, tk1, k0, k1, pos)
        val = jnp.take_along_axis(tv, hit, axis=1)
        out = jnp.where(pend & stopped & matched, jnp.maximum(val, -1), out)
        pos = jnp.where(stopped, pos, (pos + window) & (size - 1))
        return pos, pend & ~stopped, out

    _, _, out = jax.lax.while_loop(cond, body, (pos, pending, out))
    return out.reshape(batch + (m,))


def insert(table: HashTable, key0, key1, values, mask, score=None, window: int = 8):
    """Batched insert with in-batch duplicates resolved: per distinct key the entry of lowest
    `score` (default: the first) writes its value (existing keys are overwritten).

    Same batching as `find_or_claim`. Returns (table, keep (..., M) bool, slot (..., M) int32).
    """
    if score is None:
        score = jnp.broadcast_to(jnp.arange(key0.shape[-1], dtype=jnp.int32), key0.shape)
    dedupe = dedupe_min
    for _ in range(key0.ndim - 1):
        dedupe = jax.vmap(dedupe)
    keep = dedupe(key0, key1, score, mask)
    table, slot = find_or_claim(table, key0, key1, keep, window)
    size = table.size
    m = key0.shape[-1]
    tv = table.value.reshape((-1, size))
    tgt = jnp.where(keep, slot, size).reshape((-1, m))
    vals = jnp.broadcast_to(values, key0.shape).reshape((-1, m)).astype(jnp.int32)
    tv = jax.vmap(lambda v, t, x: v.at[t].set(x, mode="drop"))(tv, tgt, vals)
    return table.replace(value=tv.reshape(table.value.shape)), keep, slot
