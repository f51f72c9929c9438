"""Long calls release the GIL, run correctly from several Python threads, and answer Ctrl-C."""

import _thread
import sys
import threading
import time

import numpy as np
import pytest

import metaii
from metaii import _native


def sweep():
    return metaii.rcwa.sweep(np.linspace(0, 300e-9, 24), [460e-9, 547e-9, 630e-9], harmonics=25)


def test_two_threads_calling_at_once_get_the_results_of_one():
    want_sweep = sweep().t00
    want_eia = metaii.render("paper-ar", scene="paper-ar").eia
    results = {}

    def work(name, f):
        results[name] = f()

    threads = [
        threading.Thread(target=work, args=("sweep", lambda: sweep().t00)),
        threading.Thread(target=work, args=("eia", lambda: metaii.render("paper-ar", scene="paper-ar").eia)),
        threading.Thread(target=work, args=("sweep2", lambda: sweep().t00)),
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert np.array_equal(results["sweep"], want_sweep) and np.array_equal(results["sweep2"], want_sweep)
    assert np.array_equal(results["eia"], want_eia)


def test_another_python_thread_runs_while_a_long_call_computes():
    """The main thread counts while a worker thread runs a real sweep, with forced GIL switches turned off: the
    main thread can only run during the call if the call released the GIL."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(10.0)
    state, during, result = [0], [0], []

    def call():
        state[0] = 1
        # One thread of work, so the counting thread has a core of its own on a two-core machine.
        result.append(metaii.rcwa.sweep(np.linspace(0, 300e-9, 48), [460e-9, 547e-9, 630e-9], harmonics=25, parallel=False))
        state[0] = 2

    try:
        t = threading.Thread(target=call)
        t.start()
        while state[0] != 2:
            if state[0] == 1:
                during[0] += 1
            time.sleep(0)  # releases the GIL, so the worker thread can start and finish
        t.join()
    finally:
        sys.setswitchinterval(old)
    assert result[0].t00.shape == (3, 48)
    # Holding the GIL for the whole sweep would leave `during` at 0 (at most 1, checked by hand with a
    # GIL-holding pure-Python loop in place of the sweep).
    assert during[0] > 20, during[0]


def test_ctrl_c_interrupts_a_long_call(sigint):
    # interrupt_main() sets the same flag as SIGINT; the waiting call re-takes the GIL every SIGNAL_POLL_S.
    threading.Timer(0.2, _thread.interrupt_main).start()
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        _native._sleep(30.0)
    # Any answer before the 30 s call would have ended shows the interrupt was taken (the poll is 0.1 s).
    assert time.perf_counter() - t0 < 15.0
    # The interpreter and the package still work.
    assert metaii.System.load().mode == "virtual"
