"""scipy.signal's lfilter for the sensor models' first-order Gauss-Markov recursions, imported
when first used (scipy.signal pulls scipy.stats: about 0.1 s of every command's start otherwise)."""


def lfilter(*args, **kw):
    """scipy.signal.lfilter (same arguments)."""
    from scipy.signal import lfilter as _lf

    return _lf(*args, **kw)
