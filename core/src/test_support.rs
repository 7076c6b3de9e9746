//! What the unit tests share (test builds only, which have `std`).

/// Runs `f` on a thread with a stack large enough for debug builds, which build the big
/// workspaces on the stack before boxing them.
pub(crate) fn big_stack(f: impl FnOnce() + Send + 'static) {
    std::thread::Builder::new()
        .stack_size(256 << 20)
        .spawn(f)
        .expect("test thread spawned")
        .join()
        .expect("test thread");
}

/// Marsaglia's xorshift32 from `seed` (not 0): the tests' reproducible noise.
pub(crate) fn xorshift(mut h: u32) -> impl FnMut() -> u32 {
    move || {
        h ^= h << 13;
        h ^= h >> 17;
        h ^= h << 5;
        h
    }
}
