"""SIGTERM noted as well as raised: a library that wraps the exception of a Python callback (Dr.Jit's
custom operations do, as RuntimeError) must not hide it (translucency/_signals.py)."""

from __future__ import annotations

import os
import signal
import time

import pytest

from translucency._signals import Terminated, sigterm_raises, sigterm_received


def _library_call_wrapping_its_callbacks_errors() -> None:
    """What Dr.Jit does around a custom operation's Python code: any exception becomes its own."""
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler runs here, inside the "callback"
    except BaseException as exc:
        raise RuntimeError("error while performing a custom differentiable operation") from exc


def test_a_sigterm_wrapped_by_a_library_is_still_seen_and_the_handler_is_restored():
    before = signal.getsignal(signal.SIGTERM)
    with sigterm_raises():
        assert not sigterm_received()
        with pytest.raises(RuntimeError) as caught:
            _library_call_wrapping_its_callbacks_errors()
        assert isinstance(caught.value.__cause__, Terminated) and sigterm_received()
    assert signal.getsignal(signal.SIGTERM) is before
    with sigterm_raises():  # a new block starts with nothing received
        assert not sigterm_received()
