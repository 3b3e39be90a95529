"""The NED-vs-wander pair run (issue 30's parity checks): one simulated flight filtered in the
NED and the wander-azimuth frame from the same initial error (pipeline.aided_from_sim on the same
simulation, only ``[nav] frame`` changed), for the tests that compare the two solutions
(tests/test_gnss_tight.py, tests/test_magnetometer.py; the bounds are in tests/_navdiff.py's users)."""

import dataclasses


def ned_and_wander(sc, sim=None):
    """{"ned": AidedResult, "wander": AidedResult} of scenario ``sc`` (its simulation ``sim``,
    simulated here when None) filtered in each frame."""
    from irsfusion.pipeline import aided_from_sim, filter_config
    from irsfusion.simulate import simulate

    sim = simulate(sc) if sim is None else sim
    out = {}
    for frame in ("ned", "wander"):
        scf = sc.replace(nav=dataclasses.replace(sc.nav, frame=frame))
        out[frame] = aided_from_sim(dataclasses.replace(sim, scenario=scf), filter_config(scf))
    return out
