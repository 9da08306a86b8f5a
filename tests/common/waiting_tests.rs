//! More test threads for a binary whose tests wait on real time.
//!
//! libtest runs as many tests at once as there are cores, two on CI. The hw
//! binary's tests spend their time waiting (sessions paced by the clock,
//! silences and timeouts of a few hundred ms) in threads of the test
//! process, not on the CPU: two at a time it took 10.6 s of wall time for
//! 0.6 s of CPU, eight at a time 3.5 s. Not for the loopback tests: theirs
//! are whole run-hw processes at 1 kHz with p = 1500, and four at a time
//! beside CI's lowest-priority builds one missed its deadlines.
//!
//! The binary says how many (`WAITING_TEST_THREADS`, at its root);
//! `RUST_TEST_THREADS` (or `--test-threads`) still decides when it is set.

#[ctor::ctor(unsafe)]
fn more_test_threads_for_waiting_tests() {
    if std::env::var_os("RUST_TEST_THREADS").is_none() {
        // Before main, so before libtest reads it and before any thread.
        std::env::set_var("RUST_TEST_THREADS", super::WAITING_TEST_THREADS);
    }
}
