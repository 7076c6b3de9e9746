pub mod synth;

/// Runs `f` on a thread with a stack large enough for debug builds' temporaries of the big
/// workspaces.
pub fn big_stack<F: FnOnce() + Send + 'static>(f: F) {
    std::thread::Builder::new()
        .stack_size(256 << 20)
        .spawn(f)
        .unwrap()
        .join()
        .unwrap();
}
