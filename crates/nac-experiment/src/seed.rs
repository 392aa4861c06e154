//! The derivation of every random stream from a master seed (shared with `cargo xtask
//! reproduce`): a stream is named by a tag and an index, so trial `i` of an experiment draws
//! the same numbers however many trials run and on however many threads.

/// Derives the seed of stream `index` of experiment `tag` from the master seed.
pub fn stream_seed(master: u64, tag: &str, index: u64) -> (u64, u64) {
    // FNV-1a of the tag keeps experiments' streams apart; the index selects the PCG stream
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in tag.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    (master ^ h, index)
}

/// A seeded generator for stream `index` of experiment `tag`.
pub fn rng_for(master: u64, tag: &str, index: u64) -> rand_pcg::Pcg64 {
    let (s, i) = stream_seed(master, tag, index);
    rand_pcg::Pcg64::new(s as u128 | ((s as u128) << 64), i as u128)
}
