"""Heavy calls release the GIL: another Python thread runs while they work."""

import sys
import threading

import numpy as np

import frog_py


def share_during(call):
    """The share of `call`'s wall time in which a busy Python thread ran.

    The spinner adds up only the short steps between its own iterations: a
    step longer than `GAP` means it was waiting for the GIL (or for a core),
    and that wait is not counted. A call that holds the GIL throughout
    leaves it a few switch intervals at either end, a share near 0 however
    fast the machine; a call that releases it leaves it most of the call,
    or a third when the call's own threads take both cores. A share, not a
    count: a count of iterations measured the machine's speed as much as the
    GIL (a slow CI spell made a held GIL's count pass the threshold).
    """
    from time import perf_counter

    GAP = 5e-4
    ran, started, stop = [0.0], threading.Event(), threading.Event()

    def spin():
        last = perf_counter()
        started.set()
        while not stop.is_set():
            now = perf_counter()
            if now - last < GAP:
                ran[0] += now - last
            last = now

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    t = threading.Thread(target=spin)
    t.start()
    try:
        started.wait()
        ran_before, t0 = ran[0], perf_counter()
        call()
        t1, ran_after = perf_counter(), ran[0]
    finally:
        stop.set()
        t.join()
        sys.setswitchinterval(old)
    return (ran_after - ran_before) / (t1 - t0)


def big_case(scans=20000, seed=0):
    rng = np.random.default_rng(seed)
    gn = rng.integers(0, 5, scans)
    dn = rng.integers(0, 30, scans)
    gt = rng.uniform(-8, 8, (int(gn.sum()), 2)).astype(np.float32)
    det = np.column_stack([rng.uniform(0, 1, int(dn.sum())), rng.uniform(-8, 8, (int(dn.sum()), 2))]).astype(np.float32)
    return gt, np.cumsum(gn) - gn, gn, det, np.cumsum(dn) - dn, dn


# Between a held GIL's share (about 0.01 here, a few switch intervals over a
# call of a second) and a released one's (0.3 to 1.0).
RELEASED = 0.15


def test_the_probe_sees_a_held_gil():
    values = list(np.random.default_rng(2).uniform(size=1_000_000))
    assert share_during(lambda: sorted(values)) < RELEASED


def test_evaluate_releases_the_gil():
    args = big_case()
    assert share_during(lambda: frog_py.evaluate(*args)) > RELEASED


def test_decode_releases_the_gil():
    grid = frog_py.AnchorGrid()
    outputs = np.random.default_rng(1).uniform(0, 1, (256, 120, 30, 3)).astype(np.float32)
    assert share_during(lambda: grid.decode(outputs, 0.01)) > RELEASED


def test_simulate_releases_the_gil():
    assert share_during(lambda: frog_py.simulate(3000, seed=1)) > RELEASED


def test_segmentation_labels_release_the_gil():
    d = frog_py.simulate(3000, seed=2)
    assert share_during(lambda: frog_py.segmentation_labels(d["scans"], d["circles"], d["circle_idx"], d["circle_num"])) > RELEASED


def test_ctrl_c_during_long_work_is_a_keyboard_interrupt():
    """A SIGINT while the work runs without the GIL surfaces as
    KeyboardInterrupt when it returns, not as a panic (the first call that
    returned arrays once looked NumPy's C API up then, and the pending
    interrupt made the numpy crate panic)."""
    import signal
    import subprocess
    import sys
    import time

    script = (
        "import frog_py, sys\n"
        "import time\n"
        "g = frog_py.ScanGeometry(1, fov=0.01, near=0.1, far=10, person_radius=0.4)\n"
        # Long enough on any machine: about 3 s at this machine's speed.
        "t = time.perf_counter(); frog_py.simulate(20_000, geometry=g); t = time.perf_counter() - t\n"
        "n = min(10_000_000, max(20_000, int(20_000 * 3.0 / max(t, 1e-6))))\n"
        "print('ready', flush=True)\n"
        "try:\n"
        "    frog_py.simulate(n, geometry=g)\n"
        "    print('finished')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted')\n"
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert "PanicException" not in err, err
    assert out.strip() in ("interrupted", "finished"), (out, err)
    assert out.strip() == "interrupted", "simulate ended before the signal: make the work longer"
